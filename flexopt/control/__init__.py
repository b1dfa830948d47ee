"""Body controllers (paper §5.1, Algorithm 3) and our prioritized QP."""
from .controllers import (CONTROLLERS, ClosestController, Controller, IKController, PinvController,
                          QPController, StepResult, controller_from_state, make_controller)
from .settings import ControllerSettings
from .state import ControllerState
from .targets import BodyTargets, body_targets, default_body_points

__all__ = ["CONTROLLERS", "BodyTargets", "ClosestController", "Controller", "ControllerSettings",
           "ControllerState", "IKController", "PinvController", "QPController", "StepResult",
           "body_targets", "controller_from_state", "default_body_points", "make_controller"]
