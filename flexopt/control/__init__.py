"""Body controllers (paper §5.1, Algorithm 3) and our prioritized QP."""
from .controllers import (CONTROLLERS, ClosestController, Controller, IKController, PinvController,
                          QPController, StepResult, make_controller)
from .settings import ControllerSettings
from .targets import BodyTargets, body_targets, default_body_points

__all__ = ["CONTROLLERS", "BodyTargets", "ClosestController", "Controller", "ControllerSettings",
           "IKController", "PinvController", "QPController", "StepResult", "body_targets",
           "default_body_points", "make_controller"]
