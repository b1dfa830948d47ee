"""Body controllers (paper §5.1, Algorithm 3) and our prioritized QP.

The QP is stacked from tasks (:mod:`.tasks`) and limits (:mod:`.limits`), each an object of one
protocol (:mod:`.protocol`), the built-ins written once in CasADi and compiled together
(:mod:`.stepfunction`), placed by the priorities (:mod:`.priorities`), stacked by
:func:`.qp.build_qp` from the step's state (:mod:`.step_state`).
"""
from .controllers import (CONTROLLERS, ClosestController, Controller, IKController, PinvController,
                          QPController, StepResult, controller_from_state, make_controller)
from .protocol import Limit, Rows, Task, UserLimit
from .qp import QPProblem
from .reference import LearnedPath
from .settings import ControllerSettings
from .state import ControllerState
from .step_state import StepState
from .targets import BodyTargets, default_body_points

__all__ = ["CONTROLLERS", "BodyTargets", "ClosestController", "Controller", "ControllerSettings",
           "ControllerState", "IKController", "LearnedPath", "Limit", "PinvController", "QPController", "QPProblem",
           "Rows", "StepResult", "StepState", "Task", "UserLimit", "controller_from_state", "default_body_points",
           "make_controller"]
