"""An optional, low-overhead clock of the parts of a control step (for benchmarks and profiling).

A controller whose ``timer`` attribute is a :class:`StepTimer` calls ``timer.lap(part)`` at the end
of each part of its step; the time since the previous lap (ns, ``time.perf_counter_ns``) is added
to that part. With ``timer = None`` (the default) the cost is one attribute test per part.
"""
from __future__ import annotations

from time import perf_counter_ns


class StepTimer:
    """Accumulates wall time per named part, ns. ``start()`` before a step, ``take()`` after it."""

    __slots__ = ("parts", "_last")

    def __init__(self) -> None:
        self.parts: dict[str, int] = {}
        self._last = perf_counter_ns()

    def start(self) -> None:
        """Start the clock: the next lap counts from now."""
        self._last = perf_counter_ns()

    def lap(self, part: str) -> None:
        """Charge the time since the previous lap (or start) to ``part``."""
        now = perf_counter_ns()
        self.parts[part] = self.parts.get(part, 0) + now - self._last
        self._last = now

    def take(self) -> dict[str, int]:
        """The parts accumulated since the last take (ns), and reset."""
        parts, self.parts = self.parts, {}
        return parts
