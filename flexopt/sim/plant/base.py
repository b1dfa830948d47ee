"""The plant interface: what the simulator drives. A plant takes the commanded configuration of
every control period and returns the true body at its end (a BodySample: the backbone the
clearance and the metrics are computed on, and the tip the surgeon closes the loop on)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BodySample:
    """One configuration's body: backbone (S, 3) m and s (S,) m (signed distance from the trocar),
    the part inside the patient (from the port), base/middle/tip points (3, 3) m and which are
    inside, and the trocar error: distance of the body at distance 0 from the port, m (0 when the
    rigid shaft crosses the port or the body has not entered; on an arm, then the distance of the
    shaft's line from the port)."""

    points: np.ndarray
    s: np.ndarray
    inside: np.ndarray
    track: np.ndarray
    track_inside: np.ndarray
    trocar_error: float


class Plant:
    """The simulated robot behind the controller's commands.

    ``reset(q0)`` the body at the start, ``follow(q)`` the command as the actuators can follow
    it this period (the simulator keeps that as its command: a command the plant cannot follow
    must not wind up), ``step(q)`` one control period toward it (n_dof,, within the limits),
    ``reset`` and ``step`` returning the true body (a BodySample)."""

    def reset(self, q: np.ndarray) -> BodySample:
        raise NotImplementedError

    def follow(self, q: np.ndarray) -> np.ndarray:
        return q

    def step(self, q: np.ndarray, forces: np.ndarray | None = None) -> BodySample:
        raise NotImplementedError
