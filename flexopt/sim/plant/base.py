"""The plant interface: what the simulator drives. A plant takes the commanded configuration of
every control period and returns the true body at its end (a BodySample: the backbone the
clearance and the metrics are computed on, and the tip the surgeon closes the loop on)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the simulator imports this module
    from ..simulator import BackboneSampler, BodySample


class Plant:
    """The simulated robot behind the controller's commands.

    ``reset(q0)`` the body at the start, ``follow(q)`` the command as the actuators can follow
    it this period (the simulator keeps that as its command: a command the plant cannot follow
    must not wind up), ``step(q)`` one control period toward it (n_dof,, within the limits),
    ``reset`` and ``step`` returning the true body (flexopt.sim.simulator.BodySample)."""

    def reset(self, q: np.ndarray) -> "BodySample":
        raise NotImplementedError

    def follow(self, q: np.ndarray) -> np.ndarray:
        return q

    def step(self, q: np.ndarray) -> "BodySample":
        raise NotImplementedError


class KinematicPlant(Plant):
    """The controller's own PCC model, exactly as commanded (the default): the body is the PCC
    body of the command, sampled by ``sampler`` (the simulator's BackboneSampler)."""

    def __init__(self, sampler: "BackboneSampler"):
        self.sampler = sampler

    def reset(self, q: np.ndarray) -> "BodySample":
        return self.sampler(q)

    def step(self, q: np.ndarray) -> "BodySample":
        return self.sampler(q)
