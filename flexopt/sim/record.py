"""What a run records: RunRecord, the rows of every control step with the run's scene,
controller and model (written as ``trajectory.npz`` and ``metrics.json`` by flexopt.sim.metrics)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..control import ControllerSettings
from ..learning import OnlineGMM
from .scene import Problem


@dataclass
class RunRecord:
    """Everything a run records, one row per control step (see ``trajectory.npz`` in the README)."""

    arrays: dict[str, np.ndarray]
    phase_names: list[str]
    problem: Problem
    controller: str
    settings: ControllerSettings
    final_mixture: dict[str, np.ndarray]
    retraction: dict[str, Any] = field(default_factory=dict)
    #: (steps taken, mixture) snapshots of the controller's model (flexopt.sim.history)
    mixture_history: list = field(default_factory=list)
    #: further arrays that trajectory.npz saves as they are: the zones given during the run and
    #: when they held, and each step's zone_clearance (flexopt.sim.forbidden.zone_arrays)
    saved: dict[str, np.ndarray] = field(default_factory=dict)


def mixture_arrays(model: OnlineGMM) -> dict[str, np.ndarray]:
    """{gmm_priors, gmm_means, gmm_covariances} of an OnlineGMM (copies; m, m^2), as run files
    store them."""
    return {"gmm_priors": model.priors, "gmm_means": model.means, "gmm_covariances": model.covariances}


def status_array(statuses: Sequence[str]) -> np.ndarray:
    """The steps' statuses as a string array as wide as the longest: never cut (a fixed width
    would cut a status of several reasons), never an object array (run files load without pickle)."""
    return np.array(list(statuses), dtype=str) if len(statuses) else np.zeros(0, dtype="U1")
