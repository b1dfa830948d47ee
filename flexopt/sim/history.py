"""The controller's mixture over time (paper Figs. 10-11: the free space learned as the surgeon
explores), as snapshots of the whole mixture at a few steps.

A run keeps a snapshot before its first step, every ``Simulation.HISTORY_EVERY`` steps and at the
end of every phase. In ``trajectory.npz`` (and checkpoints) the snapshots are packed into five
arrays, so a run with S snapshots of K_1 ... K_S components costs sum(K_i) (1 + D + D^2) numbers:

- ``gmm_history_step`` (S,): steps taken when the snapshot was taken (0: the initial model),
- ``gmm_history_size`` (S,): its number of components K_i,
- ``gmm_history_priors`` (sum K_i,), ``gmm_history_means`` (sum K_i, D) in m and
  ``gmm_history_covariances`` (sum K_i, D, D) in m^2: the components of every snapshot in turn,
  over xi = [L, x, y, z] (D = 4).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

PREFIX = "gmm_history_"
Snapshot = tuple[int, Mapping[str, np.ndarray]]


def pack_history(snapshots: list[Snapshot]) -> dict[str, np.ndarray]:
    """The five ``gmm_history_*`` arrays of a list of (step, {gmm_priors, gmm_means,
    gmm_covariances})."""
    mixtures = [m for _, m in snapshots]
    dim = mixtures[0]["gmm_means"].shape[1] if mixtures else 4
    return {f"{PREFIX}step": np.array([s for s, _ in snapshots], int),
            f"{PREFIX}size": np.array([len(m["gmm_priors"]) for m in mixtures], int),
            f"{PREFIX}priors": np.concatenate([m["gmm_priors"] for m in mixtures] or [np.zeros(0)]),
            f"{PREFIX}means": np.concatenate([m["gmm_means"] for m in mixtures] or [np.zeros((0, dim))]),
            f"{PREFIX}covariances": np.concatenate([m["gmm_covariances"] for m in mixtures]
                                                   or [np.zeros((0, dim, dim))])}


def unpack_history(arrays: Mapping[str, np.ndarray], prefix: str = PREFIX) -> list[Snapshot]:
    """The snapshots back from the arrays of :func:`pack_history` (keys ``prefix`` + name);
    [] when there are none (a run file written before the history was recorded)."""
    if f"{prefix}step" not in arrays:
        return []
    ends = np.cumsum(arrays[f"{prefix}size"])
    out = []
    for step, end, size in zip(arrays[f"{prefix}step"], ends, arrays[f"{prefix}size"]):
        part = slice(int(end - size), int(end))
        out.append((int(step), {"gmm_priors": np.asarray(arrays[f"{prefix}priors"][part]),
                                "gmm_means": np.asarray(arrays[f"{prefix}means"][part]),
                                "gmm_covariances": np.asarray(arrays[f"{prefix}covariances"][part])}))
    return out
