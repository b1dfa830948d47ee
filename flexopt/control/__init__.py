"""Body controllers (paper §5.1, Algorithm 3) and our prioritized QP.

The QP is stacked from tasks (:mod:`.tasks`) and limits (:mod:`.limits`), each written once in
CasADi and compiled together (:mod:`.stepfunction`), placed by the priorities (:mod:`.priorities`).
"""
from .controllers import (CONTROLLERS, ClosestController, Controller, IKController, PinvController,
                          QPController, StepResult, controller_from_state, make_controller)
from .limits import UserLimit
from .qp import QPProblem
from .reference import LearnedPath
from .settings import ControllerSettings
from .state import ControllerState
from .targets import BodyTargets, default_body_points

__all__ = ["CONTROLLERS", "BodyTargets", "ClosestController", "Controller", "ControllerSettings",
           "ControllerState", "IKController", "LearnedPath", "PinvController", "QPController", "QPProblem",
           "StepResult", "UserLimit", "controller_from_state", "default_body_points", "make_controller"]
