"""Side-by-side runs of several controllers (and setting sweeps) on the same scene and seeds."""
from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ConfigError
from .metrics import run_metrics, write_run
from .scene import Problem
from .simulator import simulate


def variants(sweeps: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of the swept settings ({} when nothing is swept)."""
    keys = list(sweeps)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(sweeps[k] for k in keys))] or [{}]


def run_label(controller: str, overrides: Mapping[str, Any]) -> str:
    """The summary label of a controller and setting variant, e.g. "qp R=0.1"."""
    return controller + "".join(f" {k}={v}" for k, v in overrides.items())


def run_dir_name(label: str) -> str:
    """The folder name of a label's kept run: spaces and path separators become "_"."""
    return "".join("_" if c in " /\\" else c for c in label)


def _one(problem: Problem, controller: str, overrides: dict[str, Any], trial: int,
         keep: Path | None) -> dict[str, Any]:
    record = simulate(problem.with_seed_offset(trial), controller, overrides)
    if keep is not None:
        return write_run(record, keep)
    return run_metrics(record)


def phase_names(problem: Problem) -> list[str]:
    """The phase names of a problem's runs ("0-to", "1-explore", ...), as in metrics.json."""
    return [f"{i}-{s.kind}" for i, s in enumerate(problem.tip_path)]


def compare(problem: Problem, controllers: Sequence[str], trials: int = 1,
            sweeps: Mapping[str, Sequence[Any]] | None = None, jobs: int = 1,
            runs_dir: str | Path | None = None, phase: str | None = None) -> dict[str, Any]:
    """Run every controller x setting variant x trial (trial k reseeds the random phases by k).
    Returns the per-run metrics and a summary row per (controller, variant), over the whole runs
    or over one ``phase`` (a name of :func:`phase_names`). With ``runs_dir``, trial 0 of each row
    is also written (write_run) to runs_dir/run_dir_name(label)/, for figures."""
    from joblib import Parallel, delayed

    if phase is not None and phase not in phase_names(problem):
        raise ConfigError(f"--phase must be one of {', '.join(phase_names(problem))}, got {phase!r}")

    combos = [(c, v, k) for c in controllers for v in variants(sweeps or {}) for k in range(trials)]
    keep = [Path(runs_dir) / run_dir_name(run_label(c, v)) if runs_dir is not None and k == 0 else None
            for c, v, k in combos]
    runs = Parallel(n_jobs=jobs)(delayed(_one)(problem, c, v, k, d) for (c, v, k), d in zip(combos, keep))
    rows = []
    for c in controllers:
        for v in variants(sweeps or {}):
            ms = [m for (cc, vv, _), m in zip(combos, runs) if cc == c and vv == v]
            if phase is not None:
                ms = [dict(m["phases"][phase], retraction=m["retraction"]) for m in ms]
            rows.append(summarise(c, v, ms))
    return {"problem": problem.name, "trials": trials, "sweeps": dict(sweeps or {}), "phase": phase,
            "summary": rows, "runs": [dict(m, overrides=v, trial=k) for (c, v, k), m in zip(combos, runs)]}


def summarise(controller: str, overrides: dict[str, Any], ms: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate the runs of one controller and variant."""
    def vals(key):
        return np.array([m[key] for m in ms if m.get(key) is not None], float)

    ratios = [m["length_ratio"] for m in ms if m.get("length_ratio")]
    trocar = vals("trocar_error_max")  # while the body is inside (none: it never was)
    return {
        "label": run_label(controller, overrides),
        "controller": controller,
        "overrides": overrides,
        "trials": len(ms),
        "collision_probability": float(vals("collision_fraction").mean()),
        "runs_with_collision": int(sum(m["collision_steps"] > 0 for m in ms)),
        "min_clearance": float(vals("min_clearance").min()) if vals("min_clearance").size else None,
        "mean_clearance": float(vals("mean_clearance").mean()) if vals("mean_clearance").size else None,
        "length_ratio": {"mean": float(np.mean([r["mean"] for r in ratios])),
                         "min": float(min(r["min"] for r in ratios)),
                         "max": float(max(r["max"] for r in ratios))} if ratios else None,
        "limit_requests": float(vals("limit_requests").mean()),
        "tip_error_rms": float(np.mean([m["tip_error"]["rms"] for m in ms])),
        "tip_error_max": float(max(m["tip_error"]["max"] for m in ms)),
        "tip_beyond_tolerance_steps": int(sum(m.get("tip_beyond_tolerance_steps", 0) for m in ms)),
        "non_optimal_steps": int(sum(m.get("non_optimal_steps", 0) for m in ms)),
        "trocar_error_max": float(trocar.max()) if trocar.size else None,
        "step_time_median_ms": float(np.median([m["step_time_ms"]["median"] for m in ms])),
        "retraction_success": int(sum(bool(m["retraction"].get("success")) for m in ms)),
        "model_error_max": max(m["model_error"]["max"] for m in ms),
        "model_error_mean": float(np.mean([m["model_error"]["mean"] for m in ms])),
    }


HEADER = ("controller", "collision %", "runs w/ coll.", "min clear. [mm]", "length ratio [min, max]",
          "limit req.", "tip err rms/max [mm]", "trocar max [mm]", "step [ms]")


def table_rows(summary: list[dict[str, Any]]) -> list[tuple[str, ...]]:
    out = []
    for s in summary:
        lr = s["length_ratio"]
        out.append((
            s["label"], f"{100 * s['collision_probability']:.1f}", f"{s['runs_with_collision']}/{s['trials']}",
            _mm(s["min_clearance"], 1),
            "-" if lr is None else f"{lr['mean']:.2f} [{lr['min']:.2f}, {lr['max']:.2f}]",
            f"{s['limit_requests']:.0f}", f"{1e3 * s['tip_error_rms']:.2f}/{1e3 * s['tip_error_max']:.2f}",
            _mm(s["trocar_error_max"], 2), f"{s['step_time_median_ms']:.2f}"))
    return out


def _mm(x: float | None, digits: int) -> str:
    """A length in m as mm with ``digits`` decimals, "-" for None."""
    return "-" if x is None else f"{1e3 * x:.{digits}f}"


#: The column a comparison on a measured plant adds (its model error is 0 on the kinematic one).
MODEL_HEADER = "model err mean/max [mm]"


def format_table(summary: list[dict[str, Any]], markdown: bool = False) -> str:
    """The comparison table, plain text or Markdown; with the model error when it is not 0."""
    rows = [HEADER] + table_rows(summary)
    if any(s["model_error_max"] > 0 for s in summary):
        rows = [rows[0] + (MODEL_HEADER,)] + [
            r + (f"{1e3 * s['model_error_mean']:.2f}/{1e3 * s['model_error_max']:.2f}",)
            for r, s in zip(rows[1:], summary)]
    header = rows[0]
    if markdown:
        lines = ["| " + " | ".join(r) + " |" for r in rows]
        lines.insert(1, "|" + "|".join("---" for _ in header) + "|")
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))
                     for r in rows)


def write_comparison(result: dict[str, Any], out_dir: str | Path) -> None:
    """comparison.json and comparison.md into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.json").write_text(json.dumps(result, indent=2))
    scope = f", phase {result['phase']}" if result.get("phase") else ""
    md = [f"# {result['problem']}: {result['trials']} trial(s){scope}", "", format_table(result["summary"], True), ""]
    (out / "comparison.md").write_text("\n".join(md))
