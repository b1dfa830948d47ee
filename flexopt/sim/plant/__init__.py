"""The simulated robot behind the controller (the plant) and how the controller measures it."""
from __future__ import annotations

import numpy as np

from ...errors import ConfigError
from ...robot import Robot
from .base import BodySample, Plant
from .kinematic import BackboneSampler, KinematicPlant
from .sensing import Sensor
from .settings import PLANTS, SENSORS, PlantSettings, SensingSettings, check_pair, default_sensing


def make_plant(robot: Robot, settings: PlantSettings, dt: float, sampler: BackboneSampler,
               q0: np.ndarray, forces0: np.ndarray | None = None) -> Plant:
    """The plant of ``settings`` for ``robot`` at control period dt (s), starting at q0 (with the
    actuators' forces ``forces0`` (M, n) there, on an actuated model)."""
    if settings.type == "kinematic":
        return KinematicPlant(sampler)
    if robot.arm is not None:  # the rod's base motion is written for the ideal pivot and insertion
        raise ConfigError(f"plant {settings.type!r} needs the ideal carrier; {robot.name} is on the arm "
                          f"{robot.spec.carrier.arm!r} (use the kinematic plant)")
    from .rod import ElasticaPlant  # imports PyElastica (and numba) only when a rod is used

    return ElasticaPlant(robot, settings, dt, sampler, q0, forces0)


__all__ = ["BackboneSampler", "BodySample", "KinematicPlant", "PLANTS", "Plant", "PlantSettings", "SENSORS",
           "Sensor", "SensingSettings", "check_pair", "default_sensing", "make_plant"]
