"""When each forbidden zone held: the controller's record of the zones it was told
(``forbid``) and lifted (``allow``), by the control steps it had taken and their time (s), so that
a run saves zones given during it, by a script or a surgeon, with their times."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .zones import Zone, as_zone


@dataclass
class ZoneSpan:
    """A zone and when it held: from step ``from_step`` (steps taken when it was given) at
    ``from_time`` s, until step ``until_step`` at ``until_time`` s when it was lifted (None while
    in force). Times are the sum of the steps' dt since the controller was made."""

    zone: Zone
    from_step: int
    from_time: float
    until_step: int | None = None
    until_time: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The span as plain data (JSON: the zone's mapping, the numbers)."""
        return {"zone": self.zone.to_dict(), "from_step": self.from_step, "from_time": self.from_time,
                "until_step": self.until_step, "until_time": self.until_time}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ZoneSpan":
        until = data.get("until_time")
        return cls(as_zone(data["zone"]), int(data["from_step"]), float(data["from_time"]),
                   None if data.get("until_step") is None else int(data["until_step"]),
                   None if until is None else float(until))


class ZoneLog:
    """The spans of every zone given to a controller, in the order given, and the controller's
    clock: ``steps`` taken and their ``time`` (s), advanced by :meth:`tick` after each step."""

    def __init__(self, spans: list[ZoneSpan] | None = None, steps: int = 0, time: float = 0.0):
        self.spans, self.steps, self.time = list(spans or []), int(steps), float(time)

    def tick(self, dt: float) -> None:
        """One control step of ``dt`` s taken."""
        self.steps += 1
        self.time += dt

    def given(self, zone: Zone) -> None:
        """``zone`` holds from the next step on."""
        self.spans.append(ZoneSpan(zone, self.steps, self.time))

    def lifted(self, zone: Zone) -> None:
        """``zone`` (the latest span of an equal one still in force) no longer holds from the next step on."""
        span = next(s for s in reversed(self.spans) if s.zone == zone and s.until_step is None)
        span.until_step, span.until_time = self.steps, self.time

    def to_dict(self) -> dict[str, Any]:
        """The log as plain data (JSON)."""
        return {"spans": [s.to_dict() for s in self.spans], "steps": self.steps, "time": self.time}

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, zones: list[dict[str, Any]] = ()) -> "ZoneLog":
        """The log of :meth:`to_dict`; without one (a state saved before zones were logged), the
        ``zones`` in force held from step 0."""
        if data is None:
            return cls([ZoneSpan(as_zone(z), 0, 0.0) for z in zones])
        return cls([ZoneSpan.from_dict(s) for s in data["spans"]], data["steps"], data["time"])


def until_or_inf(span: ZoneSpan) -> float:
    """The span's end (s), +inf while the zone is in force."""
    return math.inf if span.until_time is None else span.until_time
