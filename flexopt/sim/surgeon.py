"""The simulated surgeon: turns ``tip_path`` segments into a tip reference, and the reference
into a tip velocity command every dt (feed-forward plus feedback on the tip error).

The surgeon sees the scene (it picks random targets that keep clear of the organs); the
controller does not. Units: m, s.
"""
from __future__ import annotations

from typing import Any, Callable, Iterator, Sequence

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..errors import ConfigError
from .geometry import ClearanceModel, point_distance
from .scene import Problem, Segment


def min_jerk(tau: np.ndarray | float) -> np.ndarray | float:
    """Minimum-jerk timing s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on tau in [0, 1] (clipped)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


Path = Callable[[float], np.ndarray]


def segment_path(segment: Segment, start: np.ndarray, clearance: ClearanceModel, source: str,
                 where: str) -> Path:
    """The tip reference p(t), t in [0, duration] s, of one segment starting at ``start`` (m).
    Every path starts at ``start`` with zero velocity and ends at rest."""
    T = float(segment.duration)
    start = np.asarray(start, float)
    if segment.kind == "to":
        return _through(np.vstack([start, *segment.via, segment.target]), T)
    if segment.kind == "explore":
        a, c = segment.amplitude, segment.cycles

        def explore(t: float) -> np.ndarray:
            tau = t / T
            env = np.sin(np.pi * tau) ** 2
            w = 2 * np.pi * c * tau
            return start + a * env * np.array([np.cos(w), np.sin(w), 0.5 * np.sin(2 * w)])
        return explore
    if segment.kind == "cut":
        a, c, d = segment.amplitude, segment.cycles, np.asarray(segment.direction)
        return lambda t: start + a * np.sin(2 * np.pi * c * min_jerk(t / T)) * d
    if segment.kind == "random":
        targets = random_targets(segment, start, clearance, source, where)
        legs = [_through(np.vstack([p, q]), T / segment.count) for p, q in zip(targets[:-1], targets[1:])]

        def random_walk(t: float) -> np.ndarray:
            k = min(int(t / (T / segment.count)), segment.count - 1)
            return legs[k](t - k * T / segment.count)
        return random_walk
    raise ValueError(segment.kind)  # retraction is driven by the simulator


def _through(points: np.ndarray, T: float) -> Path:
    """A path through ``points`` with minimum-jerk timing over T seconds (zero end velocity).

    The curve is a chord-length PCHIP interpolant: C1 and free of overshoot, so the tip never
    swings beyond its via points toward an organ the scene keeps it clear of."""
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], chords > 1e-12])
    points, u = points[keep], np.concatenate([[0.0], np.cumsum(chords[chords > 1e-12])])
    if len(points) == 1:
        return lambda t: points[0].copy()
    spline = PchipInterpolator(u, points, axis=0)
    return lambda t: spline(u[-1] * min_jerk(t / T))


def remember_last(path: Path) -> Path:
    """``path`` with its last value kept: a step asks for the reference at the start of its
    interval, which the step before asked for at the end of its own (``__wrapped__``: path)."""
    last: list[Any] = [None, None]

    def remembered(x: float) -> np.ndarray:
        if x != last[0]:
            last[:] = x, path(x)
        return last[1]
    remembered.__wrapped__ = path
    return remembered


def random_targets(segment: Segment, start: np.ndarray, clearance: ClearanceModel, source: str,
                   where: str) -> np.ndarray:
    """``count`` random tip targets (seeded) in the ball of ``radius`` around ``start``, inside
    the patient, each at least one body radius from every organ along the straight leg to it."""
    rng = np.random.default_rng(segment.seed)
    r = clearance.radius
    points = [np.asarray(start, float)]
    for k in range(segment.count):
        for _ in range(2000):
            d = rng.normal(size=3)
            cand = start + segment.radius * rng.random() ** (1 / 3) * d / np.linalg.norm(d)
            leg = points[-1][None] + np.linspace(0, 1, 12)[:, None] * (cand - points[-1])[None]
            # the tip sphere of radius r must clear every organ by one body radius: d >= r
            if cand[2] >= r and np.all(clearance.points(leg) >= 0.0):
                points.append(cand)
                break
        else:
            raise ConfigError(f"{source}: {where}.random: found no tip target {k + 1} clear of the "
                              f"organs within radius {segment.radius:g} m of {np.round(start, 4).tolist()}; give another "
                              f"{where}.random.seed or a smaller count")
    return np.array(points)


#: Most samples tip_trace takes of one segment at its control steps (more steps: evenly spaced).
MAX_TRACE_SAMPLES = 20_000


def tip_trace(tip_path: Sequence[Segment], clearance: ClearanceModel, source: str, dt: float | None = None,
              count: int = 200) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The surgeon's tip reference segment by segment, from the trocar: (index, times (n,) s into
    the segment, points (n, 3) m), sampled at every control step k dt (as the simulator asks for
    it; a segment of more than MAX_TRACE_SAMPLES steps at that many evenly spaced times) or,
    without ``dt``, at ``count`` evenly spaced times. Random segments draw their seeded targets
    as a run does; the retraction (driven by the simulator) ends the trace."""
    point = np.zeros(3)  # Robot.initial_configuration: the tip at the trocar
    for i, segment in enumerate(tip_path):
        if segment.kind == "retract":
            return
        trace = segment_path(segment, point, clearance, source, f"tip_path[{i}]")
        if dt is None:
            times = np.linspace(0.0, segment.duration, count)
        else:
            steps = max(1, int(round(segment.duration / dt)))
            times = (np.arange(steps + 1) * dt if steps <= MAX_TRACE_SAMPLES
                     else np.linspace(0.0, steps * dt, MAX_TRACE_SAMPLES + 1))
        samples = np.array([trace(t) for t in times])
        yield i, times, samples
        point = samples[-1]


def check_tip_path(problem: Problem) -> None:
    """Refuse (ConfigError, one line) a tip path that takes the tip, a sphere of the body radius,
    into an organ at any control step, naming the segment, the organ and the first time."""
    clearance = ClearanceModel(problem.obstacles, problem.robot.radius)
    _check_random_radius(problem, 0, np.zeros(3))
    for i, times, samples in tip_trace(problem.tip_path, clearance, problem.source, problem.dt):
        depth = clearance.points(samples)
        inside = np.flatnonzero(depth < 0)
        if inside.size:
            j = int(inside[0])
            organ = int(np.argmin([point_distance(o, samples[j]) for o in problem.obstacles]))
            raise ConfigError(
                f"{problem.source}: tip_path[{i}] ({problem.tip_path[i].kind}) takes the tip into "
                f"obstacles[{organ}] at t = {times[j]:.2f} s into the segment, "
                f"{-1e3 * depth[j]:.1f} mm deep (the tip is a sphere of the body radius, "
                f"{1e3 * problem.robot.radius:g} mm): move its targets clear of the organs")
        _check_random_radius(problem, i + 1, samples[-1])  # before the trace draws its targets


def _check_random_radius(problem: Problem, index: int, start: np.ndarray) -> None:
    """A random segment's targets stay in the free space around its start: its radius must not
    exceed the distance from the start to the nearest organ (beyond it the targets lie past the
    organs, where the tip can go round them but the body behind it cannot)."""
    if index >= len(problem.tip_path) or problem.tip_path[index].kind != "random" or not problem.obstacles:
        return
    radius = problem.tip_path[index].radius
    free = [point_distance(o, start) for o in problem.obstacles]
    organ = int(np.argmin(free))
    if radius > free[organ]:
        raise ConfigError(f"{problem.source}: tip_path[{index}].random.radius {radius:g} m is larger than "
                          f"the free space around its start {np.round(start, 4).tolist()} ({free[organ]:.3g} m "
                          f"to obstacles[{organ}]): its targets would lie beyond the organs; give at most {free[organ]:.3g} m")


def tip_command(reference_now: np.ndarray, reference_next: np.ndarray, tip: np.ndarray, dt: float,
                gain: float) -> np.ndarray:
    """Velocity command (m/s): the reference's motion over the step plus ``gain`` (1/s) times
    the tip error."""
    return (reference_next - reference_now) / dt + gain * (reference_now - tip)
