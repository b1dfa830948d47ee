"""Seeded random scenes for Monte Carlo studies: organ layouts that leave a corridor for a random
tip path with a corner, sized to the robot (SI units).

Every scene has the shape that makes body control matter: the tip goes a
little in, explores, then sideways and deep, with an organ on the inside of the corner and one on
its outside, so that a body cutting the corner meets the inner one. The corridor is kept wide
enough for the tip: every point of the surgeon's path stays at least one body radius plus a
random margin from every organ, and no organ comes near the trocar; the whole tip path, the random
motions included, keeps at least PATH_MARGIN body radii of clearance (sampled densely). The
corridor family (:func:`corridor_scene`) narrows that corridor; the hook family
(:func:`hook_scene`) turns the corner into a hook around an organ, within the robot's reach. With
``retract`` (a speed, m/s) a scene of any family ends with the automatic retraction.
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..robot import Robot, RobotSpec
from .geometry import ClearanceModel, Obstacle
from .scene import Problem, Segment
from .surgeon import tip_trace


#: Least clearance of the tip's path from every organ, in body radii (beyond the tip's own radius):
#: a path that grazes an organ leaves the body right behind the tip no room (a 200-scene run
#: found a random motion 0.4 mm from an organ, and the body 8 mm behind the tip touched it).
PATH_MARGIN = 0.25


def random_scene(spec: RobotSpec, seed: int, dt: float = 0.01, random_motions: int = 3,
                 retract: float | None = None) -> Problem:
    """A random corner scene for the robot ``spec`` (seeded: the same seed gives the same scene).

    Sizes scale with the robot: r its radius, L the nominal body length M L0 (1 + e). The final
    tip depth is 0.75 to 1.1 L, the corner at 0.3 to 0.45 of it, the lateral offset 1.5 to 3 r in
    a random direction, the corridor 2 r plus 0.6 to 1.6 r wide; ``random_motions`` seeded random
    tip motions of radius r / 2 end the path (0 for none); with ``retract`` (m/s), then the
    automatic retraction at that speed (the layout drawn is the same).
    """
    rng = np.random.default_rng(seed)
    r = spec.radius
    body = spec.modules * spec.rest_length * (1 + spec.nominal_elongation)
    for _ in range(100):
        depth = rng.uniform(0.75, 1.1) * body
        corner = rng.uniform(0.3, 0.45) * depth
        offset = rng.uniform(1.5, 3.0) * r
        phi = rng.uniform(0, 2 * np.pi)
        side = np.array([np.cos(phi), np.sin(phi), 0.0])
        start = np.array([0.0, 0.0, 0.6 * corner])
        bend = offset * side + np.array([0.0, 0.0, corner])
        end = offset * side + np.array([0.0, 0.0, depth])
        margins = rng.uniform(0.3, 0.8, 2) * r
        half_depth = 0.5 * (depth - corner) * rng.uniform(0.8, 1.0)
        centre_z = corner + r + margins.max() + half_depth
        organs = []
        for sign, margin in zip((-1.0, 1.0), margins):
            a_side = rng.uniform(1.0, 2.0) * r
            lateral = offset + sign * (r + margin + a_side)
            organs.append(Obstacle(tuple(lateral * side + np.array([0.0, 0.0, centre_z])),
                                   (a_side, rng.uniform(1.5, 3.0) * r, half_depth),
                                   (0.0, 0.0, float(phi))))
        clearance = ClearanceModel(tuple(organs), r)
        path = [Segment("to", 2.0, target=tuple(start)),
                Segment("explore", 4.0, amplitude=0.5 * r, cycles=2.0),
                Segment("to", 8.0, target=tuple(end), via=(tuple(bend),))]
        if random_motions:
            path.append(Segment("random", 2.0 * random_motions, count=random_motions, radius=0.5 * r,
                                seed=int(rng.integers(2 ** 31))))
        if _path_is_clear(path, clearance, PATH_MARGIN * r, source=f"scene {seed}") and not any(
                o.contains(np.zeros(3), margin=3 * r) for o in organs):
            return Problem(name=f"random-{spec.name}-{seed}", robot=spec, dt=dt, obstacles=tuple(organs),
                           tip_path=_ending(path, retract), source=f"random scene {seed}",
                           description="seeded random corner scene (flexopt.sim.scenegen)")
    raise ConfigError(f"random scene {seed}: no clear layout found for robot {spec.name}")


def _path_is_clear(path: list[Segment], clearance: ClearanceModel, margin: float, source: str) -> bool:
    """Whether the tip (a sphere of the body radius) keeps ``margin`` (m) from every organ along
    the path, at 200 samples per segment."""
    try:
        return all(np.all(clearance.points(samples) >= margin)
                   for _, _, samples in tip_trace(path, clearance, source, count=200))
    except ConfigError:
        return False


#: Clearance of the corridor scenes' tip path from the organs, m (beyond the tip's own radius):
#: narrow corridors, where a body that cuts the corner meets an organ.
CORRIDOR_MARGINS = (0.006, 0.012)


def corridor_scene(spec: RobotSpec, seed: int, dt: float = 0.01, retract: float | None = None) -> Problem:
    """A random narrow-corridor scene for the robot ``spec`` (seeded): the tip goes in along the axis, sideways over an organ that lies straight ahead,
    then deep along the corridor between that organ (on the inside of the bend) and a second one
    that closes its outside. The tip path keeps 6 to 12 mm (CORRIDOR_MARGINS) beyond the tip's
    radius from each organ; it is checked to keep the smaller margin less 1 mm everywhere
    (sampled densely), else another layout is drawn. A body that cuts the corner meets the organ
    ahead, as the tip never did.

    Sizes scale with the robot (r its radius, L its nominal body length M L0 (1 + e)): the
    sideways move at depth 0.25 to 0.35 L, the deep end 0.3 to 0.45 L below it, the organ ahead
    0.5 to 1 r wide (semi-axis) about the axis, all in a random direction about the axis. With
    ``retract`` (m/s) the path ends with the automatic retraction at that speed."""
    rng = np.random.default_rng(seed)
    r = spec.radius
    body = spec.modules * spec.rest_length * (1 + spec.nominal_elongation)
    for _ in range(100):
        m_ahead, m_outside = rng.uniform(*CORRIDOR_MARGINS, 2)
        sideways = rng.uniform(0.25, 0.35) * body
        depth = sideways + rng.uniform(0.3, 0.45) * body
        a_x = rng.uniform(0.5, 1.0) * r
        lateral = a_x + r + m_ahead  # the corridor's centre line, beside the organ ahead
        phi = rng.uniform(0, 2 * np.pi)
        side = np.array([np.cos(phi), np.sin(phi), 0.0])
        # the organ ahead: its top r + m below the sideways move, down past the deep end
        top = sideways + r + m_ahead
        a_z = 0.5 * (depth - top) + r
        ahead = Obstacle((0.0, 0.0, float(top + a_z)), (float(a_x), float(rng.uniform(1.5, 3.0) * r), float(a_z)),
                         (0.0, 0.0, float(phi)))
        # the outside organ: beyond the corridor, from above the sideways move to the deep end
        b_x = rng.uniform(1.0, 2.0) * r
        b_z = 0.5 * (depth - sideways) + r
        centre = (lateral + r + m_outside + b_x) * side + np.array([0.0, 0.0, 0.5 * (sideways + depth)])
        outside = Obstacle(_point(centre), (float(b_x), float(rng.uniform(1.5, 3.0) * r), float(b_z)),
                           (0.0, 0.0, float(phi)))
        organs = (ahead, outside)
        path = [Segment("to", 2.0, target=(0.0, 0.0, float(sideways))),
                Segment("explore", 4.0, amplitude=float(0.25 * r), cycles=2.0),
                Segment("to", 4.0, target=_point(lateral * side + np.array([0.0, 0.0, sideways]))),
                Segment("to", 6.0, target=_point(lateral * side + np.array([0.0, 0.0, depth])))]
        clearance = ClearanceModel(organs, r)
        if _path_is_clear(path, clearance, min(m_ahead, m_outside) - 0.001, source=f"corridor {seed}") and not any(
                o.contains(np.zeros(3), margin=3 * r) for o in organs):
            return Problem(name=f"corridor-{spec.name}-{seed}", robot=spec, dt=dt, obstacles=organs,
                           tip_path=_ending(path, retract), source=f"corridor scene {seed}",
                           description="seeded random narrow-corridor scene (flexopt.sim.scenegen)")
    raise ConfigError(f"corridor scene {seed}: no clear layout found for robot {spec.name}")


#: Clearance of the hook scenes' tip path from the organ, m (beyond the tip's own radius).
HOOK_MARGINS = (0.006, 0.012)
#: The hook's turn, rad: from the insertion direction to the tip's direction at the path's end.
HOOK_TURN = (0.5 * np.pi, np.pi)
#: The fraction of a reach a hook scene may use: of the soft body at full elongation for the
#: hook's arc, of the farthest insertion plus that for the whole path.
HOOK_REACH = 0.9
#: The surgeon's mean speed along the hook, m/s (the segment's duration is its length over this,
#: rounded up to whole seconds): about the speed of the shipped scenes' deep moves.
HOOK_SPEED = 0.015


def hook_scene(spec: RobotSpec, seed: int, dt: float = 0.01, retract: float | None = None) -> Problem:
    """A random stretch-and-hook scene for the robot ``spec`` (seeded): the tip goes in along the
    axis, past an organ beside it, then hooks around the organ's far end and back by 90 to 180
    degrees (HOOK_TURN): down, under the organ and, at 180 degrees, up its other side.

    In the plane of the axis and a random direction u about it, the organ (an ellipsoid, semi-
    axes a_u, a_z in that plane 0.5 to 1.25 r, r the body radius, and 1.5 to 3 r across it) lies
    at lateral distance R = max(a_u, a_z) + r + m, m 6 to 12 mm (HOOK_MARGINS); its top 0.25 to
    0.45 of the nominal body length M L0 (1 + e) below the trocar, and at least 3 r. The tip goes
    to 0.4 to 0.7 of the organ's top depth, explores, then straight in beside the organ to the
    depth of its centre, and along the circle of radius R about the centre by the hook's turn
    (HOOK_SPEED). A body that cuts the hook's corner meets the organ, as the tip
    never did.

    Checked before a layout is kept, else another is drawn: the hook's arc (R times the turn)
    is at most HOOK_REACH of the soft body's longest length M (1 + e_max) L0; the whole path at
    most HOOK_REACH of the tip's farthest distance from the trocar (the farthest insertion plus
    that); a module of nominal length L lying on the arc bends L / R, within its largest bend
    (``max_bending``, and on a model with actuators the bend its chambers reach at that length);
    the tip path keeps m less 1 mm from the organ (sampled densely) and the organ keeps 3 r from
    the trocar, where the body starts. With ``retract`` (m/s) the path ends with the automatic
    retraction at that speed."""
    rng = np.random.default_rng(seed)
    r, rest = spec.radius, spec.rest_length
    longest = spec.modules * rest * (1 + spec.max_elongation)
    farthest = Robot(spec).max_insertion + longest
    nominal = rest * (1 + spec.nominal_elongation)
    bend = spec.max_bending if spec.actuation is None else min(
        spec.max_bending, spec.actuation.largest_bend(rest, nominal))
    for _ in range(100):
        turn = rng.uniform(*HOOK_TURN)
        margin = rng.uniform(*HOOK_MARGINS)
        a_u, a_z = rng.uniform(0.5, 1.25, 2) * r
        radius = max(a_u, a_z) + r + margin
        top = max(3 * r, rng.uniform(0.25, 0.45) * spec.modules * nominal)
        centre_z = top + a_z
        phi = rng.uniform(0, 2 * np.pi)
        side = np.array([np.cos(phi), np.sin(phi), 0.0])
        if (radius * turn > HOOK_REACH * longest or centre_z + radius * turn > HOOK_REACH * farthest
                or nominal / radius > bend):
            continue
        organ = Obstacle(_point(radius * side + np.array([0.0, 0.0, centre_z])),
                         (float(a_u), float(rng.uniform(1.5, 3.0) * r), float(a_z)), (0.0, 0.0, float(phi)))
        # the circle about the organ's centre from the axis (angle 0), under the organ, and up
        angles = np.linspace(0.0, turn, max(3, int(np.ceil(turn / np.radians(15))) + 1))
        arc = [_point((radius - radius * np.cos(a)) * side + np.array([0.0, 0.0, centre_z + radius * np.sin(a)]))
               for a in angles]
        path = [Segment("to", 2.0, target=(0.0, 0.0, float(rng.uniform(0.4, 0.7) * top))),
                Segment("explore", 4.0, amplitude=float(0.25 * r), cycles=2.0),
                Segment("to", 3.0, target=(0.0, 0.0, float(centre_z))),
                Segment("to", float(np.ceil(radius * turn / HOOK_SPEED)), target=arc[-1], via=tuple(arc[1:-1]))]
        clearance = ClearanceModel((organ,), r)
        if _path_is_clear(path, clearance, margin - 0.001, source=f"hook {seed}") and not organ.contains(
                np.zeros(3), margin=3 * r):
            return Problem(name=f"hook-{spec.name}-{seed}", robot=spec, dt=dt, obstacles=(organ,),
                           tip_path=_ending(path, retract), source=f"hook scene {seed}",
                           description=f"seeded random stretch-and-hook scene (flexopt.sim.scenegen), "
                                       f"a {np.degrees(turn):.0f} degree hook")
    raise ConfigError(f"hook scene {seed}: no layout found for robot {spec.name} that its reach and "
                      f"bending allow and that keeps the tip path clear")


def _ending(path: list[Segment], retract: float | None) -> tuple[Segment, ...]:
    """The checked tip path, then the automatic retraction at ``retract`` m/s (None: none; its
    path is the learned one, known only during the run, so the check above cannot see it)."""
    return tuple(path) if retract is None else (*path, Segment("retract", None, speed=float(retract)))


def _point(p: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(v) for v in p)


#: The scene families of ``flexopt montecarlo --family``.
FAMILIES = {"corner": random_scene, "corridor": corridor_scene, "hook": hook_scene}
