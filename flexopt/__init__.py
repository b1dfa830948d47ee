"""flexopt: learned, constraint-aware body control for flexible surgical robots.

Units are SI throughout: metres, radians, seconds.
"""
from .errors import ConfigError, FlexoptError, InputError, SolverError
from .robot import Robot, RobotSpec, available_models, load_robot
from .learning import OnlineGMM, gmr, lqr_track
from .control import ControllerSettings, Limit, QPController, StepResult, Task, make_controller

__version__ = "0.1.0"
__all__ = ["ConfigError", "ControllerSettings", "FlexoptError", "InputError", "Limit", "OnlineGMM", "QPController",
           "Robot", "RobotSpec", "SolverError", "StepResult", "Task", "available_models", "gmr", "load_robot",
           "lqr_track", "make_controller"]
