"""The hook family of random scenes (flexopt.sim.scenegen.hook_scene) and its Monte Carlo."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import flexopt
from flexopt.robot import Robot, load_spec
from flexopt.sim.geometry import ClearanceModel
from flexopt.sim.montecarlo import format_summary, montecarlo
from flexopt.sim.scenegen import HOOK_MARGINS, HOOK_REACH, hook_scene
from flexopt.sim.surgeon import segment_path


def sampled(problem, clearance):
    """The tip reference of every segment at 1000 times (5 times finer than the generator checks)."""
    point, out = np.zeros(3), []
    for i, segment in enumerate(problem.tip_path):
        trace = segment_path(segment, point, clearance, "t", f"tip_path[{i}]")
        out.append(np.array([trace(t) for t in np.linspace(0.0, segment.duration, 1000)]))
        point = out[-1][-1]
    return out


@pytest.mark.parametrize("robot", flexopt.available_models())
def test_hook_scenes_are_seeded_clear_within_reach_and_hook_by_90_to_180_degrees(robot):
    spec = load_spec(robot)
    longest = spec.modules * spec.rest_length * (1 + spec.max_elongation)
    farthest = Robot(spec).max_insertion + longest
    for seed in range(4):
        a = hook_scene(spec, seed)
        assert a == hook_scene(spec, seed)
        (organ,) = a.obstacles
        clearance = ClearanceModel(a.obstacles, spec.radius)
        segments = sampled(a, clearance)
        assert min(clearance.points(s).min() for s in segments) >= HOOK_MARGINS[0] - 0.0011, seed
        assert not organ.contains(np.zeros(3), margin=3 * spec.radius)  # the body starts clear of it
        stretch, hook = segments[-2], segments[-1]
        # the organ beside the insertion path: the straight way in passes it, to the depth of its centre
        assert np.allclose(stretch[:, :2], 0.0) and stretch[-1, 2] == pytest.approx(organ.center[2])
        # the hook turns the tip from the insertion direction (+z) by 90 to 180 degrees
        end = hook[-1] - hook[-2]
        turn = np.degrees(np.arccos(end[2] / np.linalg.norm(end)))
        assert 88 <= turn <= 180, (seed, turn)
        # within the robot's reach: the hook for the soft body, the whole way in for the insertion with it
        hook_length = np.linalg.norm(np.diff(hook, axis=0), axis=1).sum()
        assert hook_length <= 1.01 * HOOK_REACH * longest
        assert stretch[-1, 2] + hook_length <= 1.01 * HOOK_REACH * farthest
        # a module of nominal length on the hook's circle (about the organ's centre, through the
        # axis) bends within its limit
        radius = np.hypot(*organ.center[:2])
        assert spec.rest_length * (1 + spec.nominal_elongation) / radius <= spec.max_bending
        assert np.allclose(np.linalg.norm(hook[[0, -1]] - organ.center, axis=1), radius)
    assert hook_scene(spec, 0).obstacles != hook_scene(spec, 1).obstacles


def test_a_robot_too_short_for_any_hook_is_refused_in_one_line():
    short = dataclasses.replace(load_spec("stiff-flop-2"), rest_length=0.01)
    with pytest.raises(flexopt.ConfigError) as err:
        hook_scene(short, 0)
    assert str(err.value).startswith("hook scene 0: no layout found for robot stiff-flop-2") and "\n" not in str(err.value)


def test_the_hook_family_runs_with_its_ftl_deviation_summarised():
    result = montecarlo(["stiff-flop-2"], ["ik"], trials=1, jobs=1, progress=False, family="hook")
    (run,) = result["runs"]
    assert result["family"] == "hook" and run["family"] == "hook" and run["steps"] > 0
    assert 0 < run["ftl_deviation_median"] <= run["ftl_deviation_max"] < 1.0
    assert result["summary"][0]["ftl_deviation_median"]["mean"] == run["ftl_deviation_median"]
    assert "median ftl deviation [mm]" in format_summary(result)
