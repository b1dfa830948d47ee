"""The summary ``flexopt run`` prints: a run's metrics in a few lines, lengths in mm."""
from __future__ import annotations

from typing import Any

from ..sim.metrics import REASON_SEPARATOR


def _mm(x: float | None, digits: int = 1) -> str:
    """A length in m as "12.3 mm", "-" for None."""
    return "-" if x is None else f"{1e3 * x:.{digits}f} mm"


def _rad(x: float | None) -> str:
    """An angle in rad, "-" for None."""
    return "-" if x is None else f"{x:.4f} rad"


def summary(metrics: dict[str, Any]) -> str:
    """The lines ``flexopt run`` prints of a run's metrics (flexopt.sim.metrics.run_metrics)."""
    lr = metrics.get("length_ratio") or {}
    rt = metrics["retraction"]
    relaxed = metrics["relaxed_steps"]
    lines = [
        f"{metrics['problem']} with {metrics['controller']}: {metrics['steps']} steps",
        f"  collisions        {metrics['collision_steps']} steps ({100 * metrics['collision_fraction']:.1f} %)",
        f"  clearance         min {_mm(metrics['min_clearance'])}, mean {_mm(metrics['mean_clearance'])}",
        f"  length ratio      mean {lr.get('mean', float('nan')):.2f}, range [{lr.get('min', float('nan')):.2f}, "
        f"{lr.get('max', float('nan')):.2f}]; steps at a length limit {metrics['length_out_of_range_steps']}",
        f"  limit requests    {metrics['limit_requests']}",
        f"  tip error         rms {1e3 * metrics['tip_error']['rms']:.3f} mm, max {1e3 * metrics['tip_error']['max']:.3f} mm; "
        f"beyond {_mm(metrics['tip_tolerance'])} on {metrics['tip_beyond_tolerance_steps']} steps",
        f"  trocar error max  {_mm(metrics['trocar_error_max'], 3)} while inside",
        _ftl_line(metrics),
        f"  step time         median {metrics['step_time_ms']['median']:.2f} ms, p99 {metrics['step_time_ms']['p99']:.2f} ms",
        _statuses_line(metrics),
        f"  relaxed           tip scaled {metrics['tip_scaled_steps']}, trocar {relaxed['trocar']}, zones {relaxed['zones']}, limits {relaxed['limits']} steps; "
        f"slack: tube {metrics['tube_slack_steps']}, explored {metrics['explored_slack_steps']} steps",
    ]
    if metrics["min_zone_clearance"] is not None:  # a forbidden zone was in force
        lines.insert(3, f"  zone clearance    min {_mm(metrics['min_zone_clearance'])}")
    model = metrics["model_error"]
    if model["max"] > 0:  # a rod plant, or measured with noise: the controller's model is off
        lines.append(f"  model error       mean {_mm(model['mean'])}, max {_mm(model['max'])} "
                     f"({metrics['plant']['type']} plant, {metrics['sensing']['type']} sensing)")
    actuation = metrics.get("actuation_error")
    if actuation and actuation["max"] > 1e-9:  # the plant's body is not the commanded arc
        lines.append(f"  actuation error   mean {_mm(actuation['mean'])}, max {_mm(actuation['max'])} "
                     f"(commanded arc's tip to the plant's)")
    if "retract" in " ".join(metrics["phases"]):
        lines.append(f"  retraction        done {rt['done']}, success {rt['success']}, min clearance {_mm(rt['min_clearance'])}")
        if "steps" in rt:  # the retraction has begun (flexopt.sim.metrics.retraction_figures)
            lines.extend(_retraction_lines(rt))
    return "\n".join(lines)


def _ftl_line(metrics: dict[str, Any]) -> str:
    """The body's follow-the-leader deviation (flexopt.sim.ftl): its median and largest over the steps."""
    ftl = metrics.get("ftl_deviation")
    return (f"  ftl deviation     median {_mm(ftl and ftl['median'])}, max {_mm(ftl and ftl['max'])} "
            f"(body from the tip's traced path at the same distance from the trocar)")


def _statuses_line(metrics: dict[str, Any]) -> str:
    """The steps of each status reason, most frequent first; every reason the steps gave, so a
    step that was not optimal is never left out (a step of several reasons counts in each)."""
    reasons = metrics["status_reasons"]
    several = any(REASON_SEPARATOR in status for status in metrics["statuses"])
    return (f"  statuses          " + ", ".join(f"{reason} {n}" for reason, n in reasons.items())
            + f" steps; not optimal {metrics['non_optimal_steps']}"
            + (" (a step of several reasons counts in each)" if several else ""))


def _retraction_lines(rt: dict[str, Any]) -> list[str]:
    """The summary's retraction figures after its first line: trocar, length limits, chattering."""
    fraction = rt["length_limit_fraction"]
    at_limit = f"{rt['length_limit_steps']} steps" + ("" if fraction is None else f" ({100 * fraction:.1f} %)")
    lines = [f"                    {rt['steps']} steps, trocar relaxed {rt['trocar_relaxed_steps']} steps, trocar error "
             f"max {_mm(rt['trocar_error_max'], 3)} while inside, a module at a length limit {at_limit}",
             f"                    largest second difference: module lengths {_mm(rt['max_length_second_difference'], 3)}, "
             f"bending {_rad(rt['max_bending_second_difference'])}"]
    if "tip_direction_error_max" in rt:
        lines[-1] += f"; tip direction error max {_rad(rt['tip_direction_error_max'])}"
    return lines
