"""Scenes, the simulated surgeon, the simulator and its metrics (paper §6)."""
from .geometry import ClearanceModel, Obstacle
from .problem import Problem, Segment, available_problems, load_problem, problem_from_dict
from .simulator import RunRecord, Simulation, simulate

__all__ = ["ClearanceModel", "Obstacle", "Problem", "RunRecord", "Segment", "Simulation",
           "available_problems", "load_problem", "problem_from_dict", "simulate"]
