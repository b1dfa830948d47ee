"""Robot descriptions and PCC kinematics (paper §3.2)."""
from .arm import Arm
from .carrier import CarrierSpec
from .robot import Robot, load_robot
from .spec import RobotSpec, available_models, load_spec

__all__ = ["Arm", "CarrierSpec", "Robot", "RobotSpec", "available_models", "load_robot", "load_spec"]
