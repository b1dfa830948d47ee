"""The console's simulation loop, apart from any view: a person's tip target in, a controller
step every dt, the state a view draws out. Units: m, rad, s.

The loop is a :class:`flexopt.sim.Simulation` driven by hand instead of by the problem's tip
path: the tip reference moves toward the target the person holds at no more than
``speed`` m/s (the surgeon's hand, rate-limited so that a long drag asks the controller for a
velocity it can follow), and :meth:`Simulation.advance` takes the control step, the physics and
the clearance as a batch run does. The scene's forbidden zones come at their times as in a run.
"""
from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..control import CONTROLLERS
from ..control.zones import Zone
from ..errors import ConfigError, FlexoptError
from ..sim import Simulation
from ..sim.record import mixture_arrays
from ..sim.scene import Problem

#: How fast (m/s) the tip reference follows the target: about the shipped scenes' insertion speed.
SPEED = 0.02
#: Rows of the run a console keeps: it runs without end and keeps no record, but the zone
#: schedule (Simulation._give_zones) reads the start of the step before.
KEPT_ROWS = 2


@dataclass(frozen=True)
class ModuleReadout:
    """One module's length L (m) in [min_length, max_length] and bending angle |theta| (rad)
    against max_bending; on a model with chambers or tendons, its shortest and longest
    actuator (m) against their range (the strain limit: on such a model the bend is limited
    by it), else None."""

    length: float
    min_length: float
    max_length: float
    bending: float
    max_bending: float
    actuators: tuple[float, float] | None = None
    actuator_range: tuple[float, float] | None = None


@dataclass(frozen=True)
class ConsoleState:
    """What the console shows at time ``t`` (s) after ``steps`` control steps.

    tip, target, reference: (3,) m, the body's tip, the person's target and the reference the
    controller is given; backbone (S, 3) m and backbone_s (S,) m: the body's samples and their
    distance from the trocar along it (negative outside the patient); clearance: the body's
    smallest distance (m) to an organ (+inf while the body is outside); status: the last step's
    (flexopt.sim.following); zones: the forbidden zones in force; means (K, 4) and covariances
    (K, 4, 4) over [L, x, y, z] (m, m^2): the controller's learned mixture (the explored space).
    """

    t: float
    steps: int
    playing: bool
    controller: str
    tip: np.ndarray
    target: np.ndarray
    reference: np.ndarray
    backbone: np.ndarray
    backbone_s: np.ndarray
    clearance: float
    status: str
    modules: tuple[ModuleReadout, ...]
    zones: tuple[Zone, ...]
    means: np.ndarray
    covariances: np.ndarray


def first_target(problem: Problem, tip: np.ndarray) -> np.ndarray:
    """Where the target starts (m): the first ``to`` segment's target of the problem's tip path
    (for the shipped scenes, inside the patient in front of the port), else the tip itself."""
    segment = problem.tip_path[0] if problem.tip_path else None
    if segment is not None and segment.kind == "to":
        return np.array(segment.target, float)
    return np.array(tip, float)


class ConsoleLoop:
    """A controller on ``problem``'s robot and organs, stepped toward a target a person moves.

    Thread-safe: a view's callbacks (set_target, play, pause, reset, set_controller) may come
    from other threads than the one that calls :meth:`step` or :meth:`run_forever`.
    """

    def __init__(self, problem: Problem, controller: str = "qp",
                 overrides: Mapping[str, Any] | None = None, speed: float = SPEED):
        if speed <= 0:
            raise ConfigError(f"console: the tip speed must be > 0 m/s, got {speed}")
        self.problem = problem
        self.overrides = dict(overrides or {})
        self.speed = float(speed)
        self.playing = False
        #: why the last step or a person's action failed, if one did (shown by the view)
        self.error = ""
        self._lock = threading.RLock()
        self._warm: set[str] = set()
        self.sim = self._new_simulation(controller)
        self.home = first_target(problem, self.sim.tip)
        self.target = self.home.copy()

    @property
    def dt(self) -> float:
        """The control period (s): the problem's."""
        return self.problem.dt

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers a person may pick (flexopt.control.CONTROLLERS)."""
        return tuple(CONTROLLERS)

    def _new_simulation(self, controller: str) -> Simulation:
        """A new run of ``controller`` at rest. The first run of each controller takes one step
        and is thrown away, so that its compiled step is loaded (or compiled, on a machine's
        first run: about 10 s) now rather than at the first step a person asks for."""
        sim = Simulation(self.problem, controller, self.overrides)
        if controller not in self._warm:
            sim.advance(sim.tip, sim.tip, 0)
            sim = Simulation(self.problem, controller, self.overrides)
            self._warm.add(controller)
        self.reference = sim.tip.copy()
        self.steps = 0
        return sim

    def set_target(self, target: Any) -> None:
        """Move the tip target (the person's handle) to ``target`` (3,) m; ignored unless finite."""
        target = np.asarray(target, float).reshape(-1)
        if target.shape == (3,) and np.all(np.isfinite(target)):
            with self._lock:
                self.target = target.copy()

    def play(self) -> None:
        """Let :meth:`run_forever` step."""
        self.playing, self.error = True, ""

    def pause(self) -> None:
        """Stop stepping; the robot holds its pose."""
        self.playing = False

    def reset(self) -> None:
        """Back to the start: the robot at rest outside the patient, a new controller (its
        learned model anew), the target at its start, paused."""
        with self._lock:
            self.playing = False
            self.sim = self._new_simulation(self.sim.controller_name)
            self.target = self.home.copy()

    def set_controller(self, name: str) -> None:
        """Run ``name`` (one of :attr:`controllers`) from the start: the robot at rest, the
        target kept. Each controller learns the free space from the rest pose, as in a run."""
        with self._lock:
            self.sim = self._new_simulation(name)

    def forbid_at_target(self, radius: float) -> Zone:
        """Forbid the body a sphere of ``radius`` m around the target from the next step on
        (the controller's ``forbid``: a person marks a place to keep away from, then moves the
        target on); ConfigError for a controller that takes no zones."""
        if not radius > 0:
            raise ConfigError(f"console: a zone's radius must be > 0 m, got {radius}")
        with self._lock:
            forbid = getattr(self.sim.ctrl, "forbid", None)
            if forbid is None:
                raise ConfigError(f"controller {self.sim.controller_name!r} takes no forbidden zones (qp does)")
            return forbid(Zone("sphere", center=tuple(float(x) for x in self.target), radius=float(radius)))

    def lift_zones(self) -> None:
        """Lift every zone in force (the controller's ``allow``), the scene's included."""
        with self._lock:
            for zone in getattr(self.sim.ctrl, "zones", ()):
                self.sim.ctrl.allow(zone)

    def step(self) -> None:
        """One control step: the reference moves at most speed * dt toward the target, the
        controller steps toward it (Simulation.advance)."""
        with self._lock:
            sim, dt = self.sim, self.dt
            gap = self.target - self.reference
            distance = float(np.linalg.norm(gap))
            reach = self.speed * dt
            following = self.target if distance <= reach else self.reference + gap * (reach / distance)
            sim.advance(self.reference, following, 0)
            self.reference = following
            self.steps += 1
            for rows in sim.rows.values():
                del rows[:-KEPT_ROWS]

    def state(self) -> ConsoleState:
        """What the console shows now."""
        with self._lock:
            sim, robot = self.sim, self.sim.robot
            rows = sim.rows
            if rows["t"]:
                backbone, s = rows["backbone"][-1], rows["backbone_s"][-1]
                clearance, status = float(rows["clearance"][-1]), str(rows["status"][-1])
            else:  # at rest, before the first step
                body = sim.sampler(sim.q)
                backbone, s = body.points, body.s
                clearance, status = sim.clearance.minimum(body.inside), "at rest"
            lengths, bending = robot.module_lengths(sim.q), robot.bending_angles(sim.q)
            if robot.actuation is None:
                actuators, span = [None] * len(lengths), None
            else:
                actuators = [(float(a.min()), float(a.max())) for a in robot.actuator_lengths(sim.q)]
                span = robot.actuation.length_range(robot.rest_length)
            modules = tuple(ModuleReadout(float(L), robot.rest_length, robot.max_length, float(b), robot.max_bending,
                                          a, span) for L, b, a in zip(lengths, bending, actuators))
            zones = getattr(sim.ctrl, "zones", None)
            if zones is None:  # a controller not told the zones: the scene's whose time has come
                zones = tuple(z for start, z in self.problem.forbidden if sim.t + 1e-9 >= start)
            mixture = mixture_arrays(sim.ctrl.model)
            return ConsoleState(sim.t, self.steps, self.playing, sim.controller_name, sim.tip.copy(),
                                self.target.copy(), self.reference.copy(), np.array(backbone), np.array(s),
                                clearance, status, modules, tuple(zones), np.array(mixture["gmm_means"]),
                                np.array(mixture["gmm_covariances"]))

    def run_forever(self, stop: threading.Event, on_step: Callable[[], None] | None = None) -> None:
        """Step at the problem's dt while playing (as fast as the steps allow when one takes
        longer), until ``stop`` is set; ``on_step()`` after each step. A step that fails pauses
        the loop and leaves its message in :attr:`error`: the page shows it, and the loop is
        still there to reset."""
        next_time = time.monotonic()
        while not stop.is_set():
            if not self.playing:
                stop.wait(0.02)
                next_time = time.monotonic()
                continue
            try:
                self.step()
            except FlexoptError as exc:
                self.playing, self.error = False, str(exc)
            except Exception as exc:  # a fault of flexopt's: the page says so, the traceback goes to stderr
                traceback.print_exc()
                self.playing, self.error = False, f"{type(exc).__name__}: {exc}"
            if on_step is not None:
                on_step()
            next_time = max(next_time + self.dt, time.monotonic())
            stop.wait(max(0.0, next_time - time.monotonic()))
