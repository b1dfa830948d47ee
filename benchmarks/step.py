"""The control step against one solve of its own QP: time, memory, import and compile time.

    python benchmarks/step.py [--steps N] [--sweep-steps N] [--memory-steps N] [--imports N]
                              [--base REV] [--out FILE.json]

- ``reference``: at M = 3 modules and K = 32 components, ``qp``, ``pinv`` and one daqp solve of
  the QP that qp's step solves (dense, its real size: built by ``ctrl.build`` at the same q,
  untimed, then daqp.solve alone timed) run in lockstep in one process, the order turning round
  every step: median and p99 of each, and their ratios to the daqp solve.
- ``sweep``: the same over M in {2, 3, 4, 6, 8} at K = 32 and K in {8, 32, 128, 256} at M = 3
  (fewer steps a cell), with the growth in M and K (benchmarks/run.py's ``growth``: <= 1 is at
  most linear).
- ``memory``: RSS during ``--memory-steps`` qp steps at the reference size, in a fresh process
  (peak, and the growth after the first 1000 steps).
- ``imports``: ``import flexopt`` beyond ``import numpy, scipy.linalg, casadi``, in fresh
  processes (median).
- ``compile``: the step functions of the reference robot compiled into an empty cache, one time
  per function and mixture capacity.
- ``--base REV``: the reference lockstep, the memory run and the import time also with the
  library of git revision REV (a temporary worktree), alternating with this checkout's in fresh
  processes, so that both sides are measured side by side on the same load.

Every compiled size a loop can reach is compiled (or loaded from the disk cache) before its
timed steps; ``compilations_while_timing`` says none happened inside.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from command import command_line  # noqa: E402
from run import COMPONENTS, MODULES, REFERENCE, growth, machine, rss_mb, stats  # noqa: E402
from scenario import DT, Loop, make_robot, tip_command  # noqa: E402

from flexopt.compiled import compilations  # noqa: E402

#: Goals: qp's median and p99 against one daqp solve of its QP, qp / pinv (medians).
GOAL_MEDIAN_RATIO, GOAL_P99_RATIO, GOAL_QP_PINV = 5.0, 15.0, 1.5
#: Goals: import time beyond numpy, scipy.linalg and casadi (s); peak RSS after the memory run (MB).
GOAL_IMPORT_S, GOAL_RSS_MB = 0.2, 120.0


def daqp_arrays(problem) -> tuple:
    """The arguments of daqp.solve for a QPProblem, as flexopt.control.solvers gives them."""
    n_box, n_in = len(problem.lb), len(problem.h)
    n_rows = n_box + n_in + len(problem.b)
    upper, lower = np.empty(n_rows), np.empty(n_rows)
    np.minimum(problem.ub, 1e30, out=upper[:n_box])
    np.maximum(problem.lb, -1e30, out=lower[:n_box])
    upper[n_box:n_box + n_in], lower[n_box:n_box + n_in] = problem.h, -1e30
    upper[n_box + n_in:] = lower[n_box + n_in:] = problem.b
    sense = np.zeros(n_rows, dtype=np.intc)
    sense[n_box + n_in:] = 5
    rows = np.ascontiguousarray(np.vstack([problem.G, problem.A]))
    return (np.ascontiguousarray(problem.P), np.ascontiguousarray(problem.c), rows, upper, lower, sense)


def lockstep(modules: int, components: int, warmup: int, steps: int) -> dict:
    """qp, pinv and one daqp solve of qp's QP, interleaved (see the module docstring)."""
    import daqp

    robot = make_robot(modules)
    loops = {"qp": Loop("qp", robot, components), "pinv": Loop("pinv", robot, components)}
    names = ("qp", "pinv", "daqp")
    times = {name: [] for name in names}
    sizes, statuses = set(), {}
    builds = compilations()
    for i in range(warmup + steps):
        qp = loops["qp"]
        problem = qp.ctrl.build(qp.q, tip_command(qp.n), DT)  # untimed: the QP the step will solve first
        args = daqp_arrays(problem)
        sizes.add((len(problem.c), len(args[2]) - len(problem.b), len(problem.b)))
        shift = i % len(names)
        for name in names[shift:] + names[:shift]:
            t0 = time.perf_counter_ns()
            if name == "daqp":
                daqp.solve(*args, primal_tol=1e-11)
            else:
                result = loops[name].step()
            elapsed = time.perf_counter_ns() - t0
            if i >= warmup:
                times[name].append(elapsed)
                if name == "qp":
                    statuses[result.status] = statuses.get(result.status, 0) + 1
    out = {"modules": modules, "components": components, "steps": steps, "warmup": warmup,
           "compilations_while_timing": compilations() - builds, "qp_status": statuses,
           "qp_sizes": [{"variables": n, "inequality_rows_and_bounds": g, "equality_rows": e}
                        for n, g, e in sorted(sizes)]}
    for name in names:
        out[name] = stats(times[name])
    daqp_median, daqp_p99 = out["daqp"]["median_us"], out["daqp"]["p99_us"]
    out["ratio_qp_daqp_median"] = out["qp"]["median_us"] / daqp_median
    out["ratio_qp_daqp_p99"] = out["qp"]["p99_us"] / daqp_p99
    out["ratio_qp_p99_daqp_median"] = out["qp"]["p99_us"] / daqp_median
    out["ratio_pinv_daqp_median"] = out["pinv"]["median_us"] / daqp_median
    out["ratio_qp_pinv_median"] = out["qp"]["median_us"] / out["pinv"]["median_us"]
    # benchmarks/run.py's growth() reads these
    out["qp"] = {"total": out["qp"], **out["qp"]}
    return out


def peak_rss_mb() -> float:
    """This process's peak RSS, MB: VmHWM, which exec resets (getrusage's ru_maxrss keeps the
    peak of the process that started this one)."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 2 ** 10


def memory(steps: int, every: int = 500) -> dict:
    """RSS (MB) during ``steps`` qp steps at the reference size: peak, at 1000 steps, at the end."""
    loop = Loop("qp", make_robot(REFERENCE[0]), REFERENCE[1])
    samples = [(0, rss_mb())]
    for i in range(1, steps + 1):
        loop.step()
        if i % every == 0 or i == 1000:
            samples.append((i, rss_mb()))
    at = dict(samples)
    first = at.get(1000, samples[-1][1])
    return {"steps": steps, "modules": REFERENCE[0], "components": REFERENCE[1], "peak_rss_mb": peak_rss_mb(),
            "rss_at_1000_mb": first, "rss_end_mb": samples[-1][1],
            "growth_after_1000_mb": samples[-1][1] - first, "components_at_end": loop.ctrl.model.n_components,
            "samples": [[int(a), float(b)] for a, b in samples]}


_IMPORT = ("import time; t0 = time.perf_counter(); import numpy, scipy.linalg, casadi; t1 = time.perf_counter(); "
           "import flexopt; t2 = time.perf_counter(); print(t1 - t0, t2 - t1, flexopt.__file__)")


def import_time(n: int, trees: dict[str, Path]) -> dict[str, dict]:
    """``import flexopt`` beyond numpy, scipy.linalg and casadi (s), in ``n`` fresh processes for
    each of ``trees`` ({side: checkout}), the sides alternating so that they share the load."""
    base: dict[str, list] = {side: [] for side in trees}
    extra: dict[str, list] = {side: [] for side in trees}
    for _ in range(n):
        for side, tree in trees.items():
            out = subprocess.run([sys.executable, "-c", _IMPORT], capture_output=True, text=True, check=True,
                                 env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tree)).stdout.split()
            assert Path(out[2]).resolve().is_relative_to(tree.resolve()), out[2]
            base[side].append(float(out[0]))
            extra[side].append(float(out[1]))
    return {side: {"processes": n, "flexopt_beyond_core_s": float(np.median(extra[side])),
                   "flexopt_beyond_core_max_s": float(np.max(extra[side])),
                   "numpy_scipy_casadi_s": float(np.median(base[side]))} for side in trees}


_COMPILE = """
import json, os, sys, time
sys.path.insert(0, {bench!r})
from scenario import Loop, make_robot, start_configuration
import flexopt
from flexopt.control.stepfunction import capacities
out = {{}}
robot = make_robot({modules})
ctrl = flexopt.make_controller("qp", robot)
t0 = time.perf_counter()
sf = ctrl._step_function()
out["kinematics_and_tasks_s"] = time.perf_counter() - t0
q = start_configuration(robot)
n_grid = sf._grid(robot.layout.tip_distance(q), False)[0]
t_cap = capacities(1, n_grid)[1]
out["grid_capacity"] = t_cap
for k in {ks!r}:
    t0 = time.perf_counter()
    sf._model(k, t_cap)
    out[f"model_K{{k}}_s"] = time.perf_counter() - t0
print(json.dumps(out))
"""


def compile_times(modules: int, ks: tuple[int, ...]) -> dict:
    """Build and compile time (s) of each step function of the M-module robot into an empty cache:
    kinematics and tasks (with the safety points) together, then the model at each capacity K."""
    with tempfile.TemporaryDirectory(prefix="flexopt-cache-") as cache:
        code = _COMPILE.format(bench=str(HERE), modules=modules, ks=tuple(ks))
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env=dict(os.environ, FLEXOPT_CACHE=cache), timeout=3600).stdout
    return {"modules": modules, **json.loads(out.strip().splitlines()[-1])}


_MEMORY = """
import json, sys
sys.path.insert(0, {bench!r})
import flexopt, step
print(json.dumps({{"file": flexopt.__file__, **step.memory({steps})}}))
"""


def fresh_memory(steps: int, tree: Path) -> dict:
    """:func:`memory` in a fresh process with the library of ``tree``: its peak is the run's alone."""
    out = subprocess.run([sys.executable, "-c", _MEMORY.format(bench=str(HERE), steps=steps)], capture_output=True,
                         text=True, check=True, env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tree)).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert Path(result.pop("file")).resolve().is_relative_to(tree.resolve())
    return result


_SIDE = """
import json, sys
sys.path.insert(0, {bench!r})
import flexopt, step
r = step.lockstep(3, 32, {warmup}, {steps})
print(json.dumps({{"file": flexopt.__file__, "lockstep": r}}))
"""


def side_by_side(base: str, rounds: int, warmup: int, steps: int, memory_steps: int, imports: int) -> dict:
    """The reference lockstep, memory run and import time with this checkout's library and with
    REV's, alternating in fresh processes (the benchmark code is this checkout's for both)."""
    root = HERE.parent
    rev = subprocess.run(["git", "-C", str(root), "rev-parse", base], check=True, capture_output=True,
                         text=True).stdout.strip()
    runs: dict[str, list] = {"this": [], "base": []}
    with tempfile.TemporaryDirectory(prefix="flexopt-base-") as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(base_tree), rev], check=True,
                       capture_output=True)
        try:
            trees = [("this", root), ("base", base_tree)]
            for i in range(rounds):
                for side, tree in trees if i % 2 == 0 else trees[::-1]:
                    code = _SIDE.format(bench=str(HERE), warmup=warmup, steps=steps)
                    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                         env=dict(os.environ, PYTHONPATH=str(tree)), cwd=str(tree)).stdout
                    result = json.loads(out.strip().splitlines()[-1])
                    assert Path(result["file"]).resolve().is_relative_to(tree.resolve()), result["file"]
                    runs[side].append(result)
                    print(f"side by side, round {i + 1}, {side}: qp {result['lockstep']['qp']['median_us']:.0f} us",
                          file=sys.stderr, flush=True)
            imported = import_time(imports, dict(trees))
            memories = {side: fresh_memory(memory_steps, tree) for side, tree in trees}
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(base_tree)],
                           capture_output=True)
    out: dict = {"base": rev, "rounds": rounds}
    for side, results in runs.items():
        lock = [r["lockstep"] for r in results]
        values = {f"{name}_{stat}": float(np.median([r[name][stat] for r in lock]))
                  for name in ("qp", "pinv", "daqp") for stat in ("median_us", "p99_us")}
        values.update({key: float(np.median([r[key] for r in lock]))
                       for key in ("ratio_qp_daqp_median", "ratio_qp_p99_daqp_median", "ratio_qp_pinv_median")})
        values["import_s"] = imported[side]["flexopt_beyond_core_s"]
        values["peak_rss_mb"] = memories[side]["peak_rss_mb"]
        values["rss_growth_after_1000_mb"] = memories[side]["growth_after_1000_mb"]
        out[side] = values
    return out


def goals(reference: dict, sweep_growth: dict, mem: dict, imports: dict) -> dict:
    """Each goal's figure and whether it is met."""
    figures = {"qp_median_over_daqp": (reference["ratio_qp_daqp_median"], GOAL_MEDIAN_RATIO),
               "qp_p99_over_daqp_median": (reference["ratio_qp_p99_daqp_median"], GOAL_P99_RATIO),
               "qp_over_pinv": (reference["ratio_qp_pinv_median"], GOAL_QP_PINV),
               "import_s": (imports["flexopt_beyond_core_s"], GOAL_IMPORT_S),
               "peak_rss_mb": (mem["peak_rss_mb"], GOAL_RSS_MB),
               **{f"growth_{k}": (sweep_growth[f"growth_{k}"], 1.0) for k in ("M", "K") if f"growth_{k}" in sweep_growth}}
    return {name: {"value": value, "goal_at_most": bound, "met": bool(value <= bound)}
            for name, (value, bound) in figures.items()}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps at the reference size")
    parser.add_argument("--sweep-steps", type=int, default=300, help="timed steps per cell of the sweep")
    parser.add_argument("--warmup", type=int, default=100, help="untimed steps before them")
    parser.add_argument("--memory-steps", type=int, default=30000, help="steps of the memory run")
    parser.add_argument("--imports", type=int, default=15, help="fresh processes timing the import")
    parser.add_argument("--no-compile", action="store_true", help="leave out the compile times (minutes)")
    parser.add_argument("--base", help="also measure git revision REV's library, side by side")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of each side with --base")
    parser.add_argument("--out", type=Path, help="write the results as JSON to this file")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    reference = lockstep(*REFERENCE, args.warmup, args.steps)
    print(f"M={REFERENCE[0]} K={REFERENCE[1]}: qp {reference['qp']['median_us']:.0f} us, "
          f"daqp {reference['daqp']['median_us']:.1f} us", file=sys.stderr, flush=True)
    cells = [(m, REFERENCE[1]) for m in MODULES] + [(REFERENCE[0], k) for k in COMPONENTS if k != REFERENCE[1]]
    sweep = []
    for m, k in cells:
        sweep.append(lockstep(m, k, min(args.warmup, 50), args.sweep_steps))
        print(f"M={m} K={k}: qp {sweep[-1]['qp']['median_us']:.0f} us", file=sys.stderr, flush=True)
    sweep_growth = growth(sweep)
    mem = fresh_memory(args.memory_steps, HERE.parent)
    imports = import_time(args.imports, {"this": HERE.parent})["this"]
    out = {"command": command_line(argv), "machine": machine(),
           "reference": reference, "sweep": sweep, "growth": sweep_growth, "memory": mem, "imports": imports}
    if not args.no_compile:
        out["compile"] = compile_times(REFERENCE[0], (8, 16, 32, 64, 128, 256))
    out["goals"] = goals(reference, sweep_growth, mem, imports)
    if args.base:
        out["side_by_side"] = side_by_side(args.base, args.rounds, args.warmup, args.steps,
                                           args.memory_steps, args.imports)
    out["wall_time_s"] = time.perf_counter() - started
    for name, g in out["goals"].items():
        print(f"{name}: {g['value']:.3g} (<= {g['goal_at_most']:g}: {'met' if g['met'] else 'NOT met'})")
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
