"""A scene as data: the Problem a problem file describes and the Segments of its tip path.

flexopt.sim.problem reads and validates problem files into these; the surgeon
(flexopt.sim.surgeon) and the simulator read them. The world frame is the trocar frame (origin
at the port, z into the patient); metres, radians, seconds.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..control.zones import Zone
from ..errors import ConfigError
from ..robot import RobotSpec
from .geometry import Obstacle
from .plant.settings import PlantSettings, SensingSettings, check_pair, default_sensing

SEGMENT_KINDS = ("to", "explore", "random", "cut", "retract")
#: What a retraction follows back: the way in's configurations (flexopt.sim.retrace) or the
#: learned path (paper §6.2; flexopt.sim.retraction).
RETRACT_ALONG = ("recorded", "learned")


def check_along(where: str, along: Any) -> str:
    """``along`` if it is one of RETRACT_ALONG, else a ConfigError naming ``where`` (the field)."""
    if along not in RETRACT_ALONG:
        raise ConfigError(f"{where} must be one of {', '.join(RETRACT_ALONG)}, got {along!r}")
    return along


@dataclass(frozen=True)
class Segment:
    """One step of the surgeon's tip path.

    kind: "to" (move to ``target`` through ``via`` points), "explore" (show the free space around
    the current point: ``amplitude`` m, ``cycles``), "random" (``count`` random tip targets within
    ``radius`` m of the current point that keep one body radius from every organ, ``seed``),
    "cut" (back and forth along ``direction``, ``amplitude`` m, ``cycles``) or "retract"
    (automatic retraction at ``speed`` m/s, ``along`` one of RETRACT_ALONG: the configurations
    recorded on the way in, reversed, or the learned path; flexopt.sim.simulator). duration in
    s (for retract: the largest time allowed, None = automatic). ``tip_direction``: for "to", the unit tangent
    the tip turns toward during the segment (the file's ``direction``, normalised; None: the
    tip's position alone is commanded).
    """

    kind: str
    duration: float | None
    target: tuple[float, float, float] | None = None
    via: tuple[tuple[float, float, float], ...] = ()
    amplitude: float = 0.0
    cycles: float = 0.0
    count: int = 0
    radius: float = 0.0
    seed: int = 0
    direction: tuple[float, float, float] | None = None
    speed: float = 0.02
    along: str = "recorded"
    tip_direction: tuple[float, float, float] | None = None


#: How far the tip may be from the surgeon's reference (m) before a step counts as not following
#: it, when a problem does not say (``tip_tolerance``).
TIP_TOLERANCE = 0.002


@dataclass(frozen=True)
class Problem:
    """A scene: robot, control period dt (s), organs, the surgeon's tip path, controller overrides,
    and the forbidden zones a surgeon or a sensor gives the controller during the run ((time from
    which it holds (s), zone) pairs, in the order given), the simulated plant and the sensing
    (None: the plant's default, see :meth:`sensing_settings`), and the tip's distance from its
    reference (m) beyond which a step counts in the summary as not following it."""

    name: str
    robot: RobotSpec
    dt: float
    obstacles: tuple[Obstacle, ...]
    tip_path: tuple[Segment, ...]
    controller: Mapping[str, Any] = field(default_factory=dict)
    feedback_gain: float = 10.0
    description: str = ""
    source: str = "<problem>"
    forbidden: tuple[tuple[float, Zone], ...] = ()
    plant: PlantSettings = field(default_factory=PlantSettings)
    sensing: SensingSettings | None = None
    tip_tolerance: float = TIP_TOLERANCE

    def sensing_settings(self) -> SensingSettings:
        """The sensing of a run: the problem's, or its plant's default (exact q for the kinematic
        plant, shape sensing for a rod)."""
        return self.sensing if self.sensing is not None else default_sensing(self.plant)

    def with_plant(self, plant: PlantSettings | None = None,
                   sensing: SensingSettings | None = None) -> "Problem":
        """The same scene on another plant and/or sensing (None: unchanged), checked together."""
        problem = dataclasses.replace(self, plant=plant or self.plant, sensing=sensing or self.sensing)
        check_pair(problem.source, problem.plant, problem.sensing_settings())
        return problem

    def with_retraction_along(self, along: str) -> "Problem":
        """The same scene, its retraction (if it ends with one) along ``along`` (RETRACT_ALONG)."""
        check_along(f"{self.source}: retract.along", along)
        if not self.tip_path or self.tip_path[-1].kind != "retract":
            return self
        last = dataclasses.replace(self.tip_path[-1], along=along)
        return dataclasses.replace(self, tip_path=(*self.tip_path[:-1], last))

    def with_seed_offset(self, offset: int) -> "Problem":
        """The same scene with every random phase reseeded (seed + offset): one Monte Carlo trial."""
        path = tuple(dataclasses.replace(s, seed=s.seed + offset) if s.kind == "random" else s
                     for s in self.tip_path)
        return dataclasses.replace(self, tip_path=path)
