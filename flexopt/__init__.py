"""flexopt: learned, constraint-aware body control for flexible surgical robots.

Units are SI throughout: metres, radians, seconds.
"""
from .errors import ConfigError, FlexoptError, InputError, SolverError
from .robot import Robot, RobotSpec, available_models, load_robot

__version__ = "0.1.0"
__all__ = ["ConfigError", "FlexoptError", "InputError", "Robot", "RobotSpec", "SolverError",
           "available_models", "load_robot"]
