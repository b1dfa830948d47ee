"""Figures of a run (``metrics.json``) and the files of a run directory (``trajectory.npz``).

Clearance is the smallest signed distance (m) between the body tube (the part inside the
patient, rigid shaft included) and any organ; negative = penetration; a step is a collision step
when it is negative. ``limit_requests`` counts the steps at which the controller's command would
have broken a hard limit before the simulator clamped it. The trocar error counts only while the
body is inside the patient (the tip's distance from the trocar along the manipulator > 0): once the
body has left, nothing crosses the port (on a carrier arm the error is then the distance of the
shaft's line from the port, which the port no longer constrains).
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..control.priorities import REASON_SEPARATOR
from ..robot.arm import load_arm
from .history import pack_history
from .record import RunRecord
from .scene import TIP_TOLERANCE


def _finite_min(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.min()) if x.size else None


def _finite_mean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def inside(a: dict[str, np.ndarray]) -> np.ndarray:
    """(T,) bool: the steps at which some of the soft body is inside the patient (the tip's signed
    distance from the trocar along the manipulator, the last column of ``backbone_s``, > 0)."""
    return a["backbone_s"][:, -1] > 0


def distance_left(a: dict[str, np.ndarray]) -> np.ndarray:
    """(T,) m: the tip's signed distance from the trocar along the manipulator (negative outside)."""
    return a["backbone_s"][:, -1]


def trocar_error_max(a: dict[str, np.ndarray], rows: np.ndarray) -> float | None:
    """Largest trocar error (m) over the steps of ``rows`` at which the body is inside the patient;
    None when it is outside at all of them."""
    err = a["trocar_error"][rows & inside(a)]
    return float(err.max()) if err.size else None


#: How close to a length limit (m) a module counts as at it.
LIMIT_TOLERANCE = 1e-6


def at_length_limit(lengths: np.ndarray, rest: float, top: float) -> np.ndarray:
    """(T,) bool: steps at which any module of ``lengths`` (T, M) m is within LIMIT_TOLERANCE of
    its shortest (``rest``) or longest (``top``) length."""
    return np.any((lengths <= rest + LIMIT_TOLERANCE) | (lengths >= top - LIMIT_TOLERANCE), axis=1)


def status_counts(statuses: np.ndarray) -> tuple[dict[str, int], dict[str, int]]:
    """({whole status: steps}, {reason: steps}) of the steps' ``statuses``, most frequent first: a
    status of several reasons joined by REASON_SEPARATOR counts once for each of its reasons."""
    whole = Counter(str(s) for s in statuses)
    reasons: Counter[str] = Counter()
    for status, n in whole.items():
        for reason in status.split(REASON_SEPARATOR):
            reasons[reason] += n
    return dict(whole.most_common()), dict(reasons.most_common())


def figures(a: dict[str, np.ndarray], robot_rest: float, robot_max: float, rows: np.ndarray,
            tip_tolerance: float = TIP_TOLERANCE) -> dict[str, Any]:
    """The metrics over the steps selected by the boolean mask ``rows``; a step whose tip is more
    than ``tip_tolerance`` (m) from its reference counts as beyond tolerance."""
    steps = int(rows.sum())
    if steps == 0:
        return {"steps": 0}
    clear = a["clearance"][rows]
    lengths = a["module_lengths"][rows]
    ratio = lengths[:, 1:] / lengths[:, :-1]
    at_limit = at_length_limit(lengths, robot_rest, robot_max)
    tip_err = np.linalg.norm(a["tip"][rows] - a["tip_ref"][rows], axis=1)
    times = a["step_time"][rows] * 1e3
    hit = clear < 0
    collisions = int(np.sum(hit))
    statuses, reasons = status_counts(a["status"][rows])
    return {
        "steps": steps,
        "collision_steps": collisions,
        "collision_fraction": collisions / steps,
        "min_clearance": _finite_min(clear),
        "mean_clearance": _finite_mean(clear),
        "limit_requests": int(a["limit_request"][rows].sum()),
        "length_ratio": ({"mean": float(ratio.mean()), "min": float(ratio.min()), "max": float(ratio.max())}
                         if ratio.size else None),
        "length_out_of_range_steps": int(at_limit.sum()),
        "tip_error": {"max": float(tip_err.max()), "rms": float(np.sqrt(np.mean(tip_err ** 2)))},
        "tip_tolerance": tip_tolerance,
        "tip_beyond_tolerance_steps": int(np.sum(tip_err > tip_tolerance)),
        # every status as the step gave it, and each of its reasons
        "statuses": statuses,
        "status_reasons": reasons,
        "non_optimal_steps": steps - statuses.get("optimal", 0),
        # the steps whose tip missed its reference by more than the tolerance, as they said so
        "cannot_follow_steps": sum(n for reason, n in reasons.items() if reason.startswith("cannot_follow")),
        # the hard levels that gave way: the trocar, the forbidden zones' rows, the user limits
        "relaxed_steps": {"trocar": int(a["trocar_relaxed"][rows].sum()),
                          "zones": _count(a, "forbidden_slack", rows),
                          "limits": reasons.get("limits_relaxed", 0)},
        # the robot's tube against the forbidden zones in force (None: no zone in the run)
        "min_zone_clearance": _finite_min(a["zone_clearance"][rows]) if "zone_clearance" in a else None,
        "trocar_error_max": trocar_error_max(a, rows),  # while the body is inside
        "step_time_ms": {"median": float(np.median(times)), "p99": float(np.percentile(times, 99))},
        "tip_scaled_steps": int(a["tip_scaled"][rows].sum()),
        "trocar_relaxed_steps": int(a["trocar_relaxed"][rows].sum()),
        "tube_slack_steps": int(np.sum(a["tube_slack"][rows] > 1e-9)),
        # the point limits (runs written before they existed have no such columns)
        "explored_slack_steps": _count(a, "explored_slack", rows),
        "explored_distance_max": float(a["explored_distance"][rows].max()) if "explored_distance" in a else 0.0,
        "forbidden_slack_steps": _count(a, "forbidden_slack", rows),
        # what the body was doing when it collided: a module at a length limit (a clamped
        # command), the tip more than 5 mm from the surgeon's reference
        "collision_steps_at_length_limit": int(np.sum(hit & at_limit)),
        "collision_steps_tip_off_5mm": int(np.sum(hit & (tip_err > 0.005))),
        # the body's largest distance from the tip's traced path at its own distance from the trocar
        # (flexopt.sim.ftl; None: a run without the column)
        "ftl_deviation": ({"median": float(np.median(a["ftl_deviation"][rows])),
                           "max": float(a["ftl_deviation"][rows].max())} if "ftl_deviation" in a else None),
        # the true body against the PCC body of the measured q (0 on the kinematic plant read exactly)
        "model_error": {"max": float(a["model_error"][rows].max()), "mean": float(a["model_error"][rows].mean())},
        # the commanded arc's tip against the plant's (0 on the kinematic plant; None: a run without the column)
        "actuation_error": ({"max": float(a["actuation_error"][rows].max()),
                             "mean": float(a["actuation_error"][rows].mean())} if "actuation_error" in a else None),
    }


def _second_difference_max(x: np.ndarray) -> float | None:
    """max over columns and steps k of |x[k+1] - 2 x[k] + x[k-1]| of x (T, M); None for T < 3."""
    return float(np.abs(np.diff(x, 2, axis=0)).max()) if len(x) >= 3 else None


def retraction_figures(a: dict[str, np.ndarray], rest: float, top: float, rows: np.ndarray) -> dict[str, Any]:
    """How the retraction (the steps of ``rows``) went, from the arrays: its steps, the largest
    trocar error while the body is inside (m, None when it never is), the steps at which the
    controller relaxed the trocar, the steps (and their fraction) with a module within
    LIMIT_TOLERANCE of a length limit, the largest second difference over the steps of the module
    lengths (m) and of the bending angles (rad) (chattering; None under 3 steps), and the largest
    tip direction error (rad) when the run records ``tip_direction_error``."""
    steps = int(rows.sum())
    at_limit = int(at_length_limit(a["module_lengths"][rows], rest, top).sum())
    out = {"steps": steps, "trocar_error_max": trocar_error_max(a, rows),
           "trocar_relaxed_steps": int(a["trocar_relaxed"][rows].sum()),
           "length_limit_steps": at_limit, "length_limit_fraction": at_limit / steps if steps else None,
           "max_length_second_difference": _second_difference_max(a["module_lengths"][rows]),
           "max_bending_second_difference": _second_difference_max(a["bending"][rows])}
    if "tip_direction_error" in a:  # a controller with a tip direction task records it
        err = a["tip_direction_error"][rows]
        err = err[np.isfinite(err)]
        out["tip_direction_error_max"] = float(err.max()) if err.size else None
    return out


def arm_arrays(record: RunRecord) -> dict[str, np.ndarray]:
    """The arm's part of trajectory.npz (none without one): arm_q (T, n) rad, arm_joint_names,
    arm_base (4, 4) (the arm's base in the trocar frame, m), arm_model (the name or path given),
    flange_frame, shaft_length (m), and arm_skeleton (T, n + 3, 3) m (Arm.skeleton) for drawing."""
    spec = record.problem.robot
    if spec.carrier is None:
        return {}
    arm = load_arm(spec.carrier)
    arm_q = record.arrays["q"][:, :arm.n_joints]
    return {"arm_q": arm_q, "arm_joint_names": np.array(arm.joint_names), "arm_base": arm.base,
            "arm_model": np.array(spec.carrier.arm), "flange_frame": np.array(spec.carrier.flange),
            "shaft_length": np.array(arm.shaft_length),
            "arm_skeleton": np.array([arm.skeleton(q) for q in arm_q]).reshape(len(arm_q), -1, 3)}


def arm_figures(record: RunRecord) -> dict[str, Any] | None:
    """How the arm did (None without one): the smallest margin of any joint to its URDF position
    limits (rad) and to its velocity limit (rad/s, from the steps of q), with the joints', and the
    largest distance of the shaft's line from the port (m) over the steps at which the shaft
    crosses the port (the base inside, the flange outside); and the largest speed of any joint as a
    fraction of its URDF velocity limit."""
    spec = record.problem.robot
    if spec.carrier is None:
        return None
    arm = load_arm(spec.carrier)
    a = record.arrays
    arm_q = a["q"][:, :arm.n_joints]
    position = np.minimum(arm_q - arm.lower, arm.upper - arm_q).min(axis=0)
    before = np.vstack([_start(record, arm)[None, :], arm_q[:-1]])  # each step's starting joints
    speed = np.abs(arm_q - before) / record.problem.dt
    velocity = (arm.velocity - speed).min(axis=0)
    rcm = [arm.rcm_error(q) for q in arm_q if 0 < arm.insertion(q) < arm.shaft_length]
    return {"joint_names": list(arm.joint_names), "position_margin": position.tolist(),
            "velocity_margin": velocity.tolist(), "min_position_margin": float(position.min()),
            "min_velocity_margin": float(velocity.min()),
            # against the arm's velocity_margin: the controller holds it at most that
            "max_velocity_fraction": float((speed / arm.velocity).max()), "shaft_crossing_steps": len(rcm),
            "rcm_error_max": float(max(rcm)) if rcm else None}


def _start(record: RunRecord, arm) -> np.ndarray:
    """The arm's joints at the run's start (the robot's initial configuration)."""
    from ..robot import Robot

    return Robot(record.problem.robot).initial_configuration()[:arm.n_joints]


def _count(a: dict[str, np.ndarray], column: str, rows: np.ndarray) -> int:
    """Steps of ``rows`` where ``column`` (a slack) is positive; 0 when the run has no such column."""
    return int(np.sum(a[column][rows] > 1e-9)) if column in a else 0


def run_metrics(record: RunRecord) -> dict[str, Any]:
    """metrics.json of a run: the figures over the whole run and per phase."""
    a = record.arrays
    spec = record.problem.robot
    rest, top = spec.rest_length, spec.rest_length * (1 + spec.max_elongation)
    out: dict[str, Any] = {"problem": record.problem.name, "controller": record.controller,
                           "robot": record.problem.robot.to_dict(), "settings": record.settings.to_dict()}
    out["plant"] = record.problem.plant.to_dict()
    out["sensing"] = record.problem.sensing_settings().to_dict()
    tolerance = record.problem.tip_tolerance
    out.update(figures(a, rest, top, np.ones(len(a["t"]), bool), tolerance))
    out["retraction"] = dict(record.retraction or {"done": False, "success": False, "min_clearance": None})
    retract = [i for i, segment in enumerate(record.problem.tip_path) if segment.kind == "retract"]
    if retract and np.any(a["phase"] == retract[0]):  # the last segment, once it has begun
        out["retraction"].update(retraction_figures(a, rest, top, a["phase"] == retract[0]))
    out["phases"] = {name: figures(a, rest, top, a["phase"] == i, tolerance)
                     for i, name in enumerate(record.phase_names)}
    arm = arm_figures(record)
    if arm is not None:
        out["arm"] = arm
    return out


def write_run(record: RunRecord, out_dir: str | Path) -> dict[str, Any]:
    """Write trajectory.npz and metrics.json into ``out_dir``; returns the metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    a = record.arrays
    np.savez_compressed(
        out / "trajectory.npz", t=a["t"], q=a["q"], tip=a["tip"], tip_ref=a["tip_ref"],
        backbone=a["backbone"], backbone_s=a["backbone_s"], module_lengths=a["module_lengths"],
        bending=a["bending"], phase=a["phase"].astype(int), phase_names=np.array(record.phase_names),
        radius=np.array(record.problem.robot.radius), clearance=a["clearance"],
        point_clearance=a["point_clearance"], point_clearance_sigma=np.array(
            [0.0, record.problem.robot.modules / 2, float(record.problem.robot.modules)]),
        trocar_error=a["trocar_error"], step_time=a["step_time"], limit_request=a["limit_request"],
        q_measured=a["q_measured"], model_error=a["model_error"], explored_slack=a["explored_slack"],
        explored_distance=a["explored_distance"], forbidden_slack=a["forbidden_slack"], status=a["status"],
        tip_direction_error=a["tip_direction_error"], ftl_deviation=a["ftl_deviation"], obstacles=np.array(json.dumps([o.to_dict() for o in record.problem.obstacles])),
        robot=np.array(json.dumps(record.problem.robot.to_dict())),
        settings=np.array(json.dumps(record.settings.to_dict())),
        **record.final_mixture, **pack_history(record.mixture_history), **arm_arrays(record), **record.saved)
    metrics = run_metrics(record)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics
