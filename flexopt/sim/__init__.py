"""Scenes, the simulated surgeon, the simulator and its metrics (paper §6)."""
from .geometry import ClearanceModel, Obstacle
from .problem import available_problems, load_problem, problem_from_dict
from .record import RunRecord
from .scene import Problem, Segment
from .simulator import Simulation, simulate

__all__ = ["ClearanceModel", "Obstacle", "Problem", "RunRecord", "Segment", "Simulation",
           "available_problems", "load_problem", "problem_from_dict", "simulate"]
