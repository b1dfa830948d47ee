"""What a message must be to be used: the guards of the loop's fail-safe.

A malformed message (joint names other than the robot's, a vector of the wrong length, a value
not finite) is refused with a reason and never used; a message whose stamp is not newer than the
last one used on its topic (out of order, or a repeat) is dropped and counted. Stamps are
compared as integer ns (``builtin_interfaces/msg/Time``: int32 sec, uint32 nanosec).
"""
from __future__ import annotations

from collections import Counter
from typing import Any, Sequence

import numpy as np


class Refused(ValueError):
    """A message not used, and why (one line)."""


def stamp_ns(header: Any) -> int:
    """The header's stamp in ns."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def time_of(ns: int) -> dict[str, int]:
    """``builtin_interfaces/msg/Time`` (dict) of a stamp in ns (>= 0)."""
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _finite(topic: str, what: str, values: Sequence[float], n: int) -> np.ndarray:
    out = np.asarray(values, dtype=float)
    if out.shape != (n,):
        raise Refused(f"{topic}: {what} has {out.size} values, the robot has {n} joints")
    if not np.isfinite(out).all():
        bad = int(np.flatnonzero(~np.isfinite(out))[0])
        raise Refused(f"{topic}: {what}[{bad}] is {out[bad]}, not a finite number")
    return out


def joint_vectors(topic: str, msg: Any, names: Sequence[str], velocity: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """(position, velocity or None) of a JointState in the robot's joint order; Refused when its
    names are not ``names`` in that order, a vector has another length or a value is not finite
    (``velocity``: the velocities must be there too)."""
    if list(msg.name) != list(names):
        got = ", ".join(msg.name[:4]) + (" ..." if len(msg.name) > 4 else "")
        raise Refused(f"{topic}: joint names [{got}] are not the robot's [{', '.join(names)}] in that order")
    position = _finite(topic, "position", msg.position, len(names))
    if velocity or len(msg.velocity):
        return position, _finite(topic, "velocity", msg.velocity, len(names))
    return position, None


def tip_velocity(topic: str, msg: Any) -> np.ndarray:
    """The linear velocity (m/s) of a TwistStamped; Refused when a value is not finite."""
    v = msg.twist.linear
    return _finite(topic, "twist.linear", [v.x, v.y, v.z], 3)


class StampGuard:
    """The newest stamp used on each topic; counts of what was dropped, by reason."""

    def __init__(self) -> None:
        self.last: dict[str, int] = {}
        self.counts: Counter[str] = Counter()

    def newer(self, topic: str, ns: int, kind: str = "") -> bool:
        """Whether a message of ``topic`` stamped ``ns`` is newer than the last one used (then it
        becomes the last); an older one is counted ``{kind}out_of_order``, the same one ``{kind}repeated``."""
        last = self.last.get(topic)
        if last is not None and ns <= last:
            self.counts[kind + ("repeated" if ns == last else "out_of_order")] += 1
            return False
        self.last[topic] = ns
        return True
