"""Monte Carlo over random scenes: every controller on the same seeded scenes, in parallel.

Trials run as independent tasks (one scene x one controller each): joblib processes on this
machine, or the workers of a Dask cluster (``scheduler``: an address such as tcp://host:8786, or
"local" for a LocalCluster here). A task depends only on (robot, seed, controller, scene family,
retraction speed), so every
backend gives the same runs in the same order.
Results carry 95 % confidence intervals: Wilson's for the probability that a run collides,
Student's t for the means. With ``retract`` (a speed, m/s) every scene ends with the automatic
retraction, and the summary adds its ``done`` and ``success`` rates (Wilson intervals), the runs
and steps with the trocar relaxed and the largest trocar error while the body is inside.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
from scipy import stats

from ..errors import ConfigError
from ..robot import load_spec
from .metrics import run_metrics
from .scene import Problem, check_along
from .scenegen import FAMILIES
from .simulator import simulate


#: Seconds to wait for a Dask scheduler to answer before giving up.
CONNECT_TIMEOUT = 30


#: What a run with a retraction keeps of its metrics.json ``retraction`` (flexopt.sim.metrics).
RETRACTION_KEYS = ("done", "success", "steps", "trocar_relaxed_steps", "trocar_error_max", "length_limit_fraction",
                   "max_length_second_difference", "max_bending_second_difference",
                   "tip_direction_error_max")  # None when the run does not record it


def trial_problem(robot: str, seed: int, family: str = "corner", retract: float | None = None,
                  along: str = "recorded") -> Problem:
    """The scene of one Monte Carlo trial: ``family``'s generated scene ``seed`` for the robot
    file ``robot``, ending with a retraction at ``retract`` m/s (None: none) along ``along``."""
    return FAMILIES[family](load_spec(robot), seed, retract=retract).with_retraction_along(along)


def _trial(robot: str, seed: int, controller: str, family: str = "corner",
           retract: float | None = None, along: str = "recorded") -> dict[str, Any]:
    m = run_metrics(simulate(trial_problem(robot, seed, family, retract, along), controller))
    keep = ("collision_steps", "collision_fraction", "min_clearance", "limit_requests", "steps")
    out = {k: m[k] for k in keep}
    out.update(robot=robot, seed=seed, controller=controller, family=family, tip_error_max=m["tip_error"]["max"],
               length_ratio_min=m["length_ratio"]["min"], length_ratio_max=m["length_ratio"]["max"],
               ftl_deviation_median=m["ftl_deviation"]["median"], ftl_deviation_max=m["ftl_deviation"]["max"])
    if retract is not None:
        out["retraction"] = {k: m["retraction"].get(k) for k in RETRACTION_KEYS}
    return out


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))


def mean_ci(values: Sequence[float]) -> dict[str, float]:
    """Mean and its 95 % Student-t interval."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    if x.size == 0:
        return {"mean": float("nan"), "low": float("nan"), "high": float("nan")}
    mean = float(x.mean())
    if x.size < 2:
        return {"mean": mean, "low": mean, "high": mean}
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return {"mean": mean, "low": mean - half, "high": mean + half}


def check_retract_speed(speed: float | None) -> None:
    """Refuse a retraction speed (m/s) that is not > 0 (None: no retraction) in one line."""
    if speed is not None and not speed > 0:
        raise ConfigError(f"--retract-speed must be > 0 m/s, got {speed}")


def retraction_summary(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The retractions of ``runs`` (their ``retraction`` entries): how many ended with the body
    out (``done``) and without collision (``success``), each as a rate with its 95 % Wilson
    interval; the runs and the steps in all with the trocar relaxed; the largest trocar error
    while the body was inside (m, None when it never was)."""
    rs = [x["retraction"] for x in runs]
    n = len(rs)
    out: dict[str, Any] = {}
    for key in ("done", "success"):
        k = sum(bool(r[key]) for r in rs)
        out.update({key: k, f"{key}_rate": k / n if n else None, f"{key}_ci": wilson(k, n)})
    errors = [r["trocar_error_max"] for r in rs if r["trocar_error_max"] is not None]
    out.update(trocar_relaxed_runs=sum((r["trocar_relaxed_steps"] or 0) > 0 for r in rs),
               trocar_relaxed_steps=sum(r["trocar_relaxed_steps"] or 0 for r in rs),
               trocar_error_max=max(errors) if errors else None)
    return out


def _local(tasks: list[tuple], jobs: int) -> Iterator[tuple[int, dict[str, Any]]]:
    """(task index, result) of every task, run by joblib processes on this machine."""
    from joblib import Parallel, delayed

    yield from enumerate(Parallel(n_jobs=jobs, return_as="generator")(delayed(_trial)(*t) for t in tasks))


def _cluster(tasks: list[tuple], scheduler: str, jobs: int
             ) -> Iterator[tuple[int, dict[str, Any]]]:
    """(task index, result) of every task, as the workers of the Dask cluster at ``scheduler``
    finish them ("local": a LocalCluster of ``jobs`` one-thread worker processes here)."""
    import os

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler == "local":
        workers = jobs if jobs > 0 else max(1, (os.cpu_count() or 1) + 1 + jobs)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
    try:
        try:
            client = Client(cluster if cluster is not None else scheduler,
                            timeout=CONNECT_TIMEOUT)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--scheduler: cannot reach a Dask scheduler at {scheduler!r} ({exc})") from None
        with client:
            futures = client.map(_trial, *zip(*tasks), pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for future, result in as_completed(futures, with_results=True):
                yield index[future.key], result
    finally:
        if cluster is not None:
            cluster.close()


def montecarlo(robots: Sequence[str], controllers: Sequence[str], trials: int, jobs: int = -1,
               progress: bool = True, scheduler: str | None = None, family: str = "corner",
               retract: float | None = None, retract_along: str = "recorded") -> dict[str, Any]:
    """``trials`` seeded random scenes of ``family`` (scenegen.FAMILIES: "corner", "corridor", "hook")
    per robot (seeds 0 .. trials - 1), every controller on each; returns the runs and a summary
    per (robot, controller). ``scheduler``: run them on a Dask cluster (an address, or "local"
    for a LocalCluster of ``jobs`` workers) instead of ``jobs`` joblib processes; the result is
    the same (``seconds`` aside). ``retract`` (m/s): every scene ends with the automatic
    retraction at that speed, along ``retract_along`` (scene.RETRACT_ALONG); the runs and the
    summary rows then carry ``retraction`` (RETRACTION_KEYS, :func:`retraction_summary`) and the
    result ``retract_speed`` and ``retract_along``."""
    if family not in FAMILIES:
        raise ConfigError(f"--family: unknown scene family {family!r}; choose one of {', '.join(FAMILIES)}")
    check_retract_speed(retract)
    check_along("--retract-along", retract_along)
    tasks = [(r, s, c, family, retract, retract_along) for r in robots for s in range(trials) for c in controllers]
    start = time.perf_counter()
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    source = _local(tasks, jobs) if scheduler is None else _cluster(tasks, scheduler, jobs)
    for done, (i, result) in enumerate(source, start=1):
        results[i] = result
        if progress:
            elapsed = time.perf_counter() - start
            eta = elapsed / done * (len(tasks) - done)
            print(f"\r{done}/{len(tasks)} runs, {elapsed:.0f} s, about {eta:.0f} s left", end="",
                  file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    runs = [r for r in results if r is not None]
    summary = []
    for robot in robots:
        for c in controllers:
            rs = [x for x in runs if x["robot"] == robot and x["controller"] == c]
            hits = sum(x["collision_steps"] > 0 for x in rs)
            summary.append({
                "robot": robot, "controller": c, "trials": len(rs),
                "collision_probability": hits / len(rs), "collision_probability_ci": wilson(hits, len(rs)),
                "collision_fraction": mean_ci([x["collision_fraction"] for x in rs]),
                "min_clearance": mean_ci([x["min_clearance"] for x in rs]),
                "limit_requests": mean_ci([x["limit_requests"] for x in rs]),
                # the runs' median follow-the-leader deviation (flexopt.sim.ftl), m
                "ftl_deviation_median": mean_ci([x["ftl_deviation_median"] for x in rs]),
            })
            if retract is not None:
                summary[-1]["retraction"] = retraction_summary(rs)
    result = {"robots": list(robots), "controllers": list(controllers), "trials": trials, "family": family,
              "scheduler": scheduler, "seconds": time.perf_counter() - start, "summary": summary, "runs": runs}
    if retract is not None:
        result["retract_speed"] = retract
        result["retract_along"] = retract_along
    return result


def _num(value: float, digits: int) -> str:
    """value rounded to ``digits``, without a minus sign on a rounded zero."""
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _rate(k: int, n: int, ci: Sequence[float]) -> str:
    """"k/n = p % [low, high]" (the 95 % interval, in %)."""
    lo, hi = ci
    return f"{k}/{n} = {_num(100 * k / n if n else float('nan'), 1)} % [{_num(100 * lo, 1)}, {_num(100 * hi, 1)}]"


def _table(rows: list[tuple[str, ...]], markdown: bool) -> str:
    """Rows (the first the header) as Markdown or as plain text in aligned columns."""
    if markdown:
        lines = ["| " + " | ".join(r) + " |" for r in rows]
        lines.insert(1, "|" + "|".join("---" for _ in rows[0]) + "|")
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows)


def format_summary(result: dict[str, Any], markdown: bool = False) -> str:
    """The Monte Carlo table: collision probability with its 95 % interval, means with theirs (the
    runs' median follow-the-leader deviation too, when every row has it)."""
    ftl = all("ftl_deviation_median" in s for s in result["summary"])
    head = ("robot", "controller", "runs colliding [95 % CI]", "collision % of steps",
            "min clearance [mm]", "limit requests") + (("median ftl deviation [mm]",) if ftl else ())
    rows = [head]
    for s in result["summary"]:
        cf, mc, lr = s["collision_fraction"], s["min_clearance"], s["limit_requests"]
        hits = round(s["collision_probability"] * s["trials"])
        rows.append((s["robot"], s["controller"], _rate(hits, s["trials"], s["collision_probability_ci"]),
                     f"{_num(100 * cf['mean'], 2)} [{_num(100 * cf['low'], 2)}, {_num(100 * cf['high'], 2)}]",
                     _interval(mc, 1e3, 1), f"{_num(lr['mean'], 0)} [{_num(lr['low'], 0)}, {_num(lr['high'], 0)}]")
                    + ((_interval(s["ftl_deviation_median"], 1e3, 2),) if ftl else ()))
    return _table(rows, markdown)


def _interval(ci: dict[str, float], scale: float, digits: int) -> str:
    """"mean [low, high]" of a :func:`mean_ci` result, each times ``scale``."""
    return f"{_num(scale * ci['mean'], digits)} [{_num(scale * ci['low'], digits)}, {_num(scale * ci['high'], digits)}]"


def format_retraction(result: dict[str, Any], markdown: bool = False) -> str:
    """The retraction table of a Monte Carlo with ``retract``: runs done (the body out) and
    successful (out without collision) with their 95 % Wilson intervals, the runs (and steps in
    all) with the trocar relaxed, the largest trocar error while inside; "" without a retraction."""
    if "retract_speed" not in result:
        return ""
    rows = [("robot", "controller", "retraction done [95 % CI]", "success [95 % CI]",
             "trocar relaxed: runs (steps)", "trocar error max inside [mm]")]
    for s in result["summary"]:
        rt, n = s["retraction"], s["trials"]
        worst = rt["trocar_error_max"]
        rows.append((s["robot"], s["controller"], _rate(rt["done"], n, rt["done_ci"]),
                     _rate(rt["success"], n, rt["success_ci"]),
                     f"{rt['trocar_relaxed_runs']}/{n} ({rt['trocar_relaxed_steps']})",
                     "-" if worst is None else _num(1e3 * worst, 2)))
    return _table(rows, markdown)


def write_montecarlo(result: dict[str, Any], out_dir: str | Path) -> None:
    """montecarlo.json and montecarlo.md into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps(result, indent=2))
    retraction = format_retraction(result, markdown=True)
    (out / "montecarlo.md").write_text(
        f"# Monte Carlo: {result['trials']} random {result.get('family', 'corner')} scenes per robot, "
        f"{result['seconds']:.0f} s\n\n"
        + format_summary(result, markdown=True) + "\n"
        + (f"\nRetraction at {result['retract_speed']:g} m/s along the {result.get('retract_along', 'learned')} "
           f"way:\n\n{retraction}\n" if retraction else ""))
