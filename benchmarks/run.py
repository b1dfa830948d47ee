"""Step-latency and memory benchmark of the body controllers.

    python benchmarks/run.py [--quick] [--sizes 3x32,2x8] [--arm-only] [--out FILE.json] [--markdown FILE.md]

For every size (modules M, mixture components K) a ``qp`` and a ``pinv`` loop run the same
scenario (benchmarks/scenario.py) with their steps interleaved, alternating which goes first, so
that a noisy machine slows both alike and their ratio holds. After a warm-up, every step is timed
with time.perf_counter_ns, whole and by part (the controllers' optional StepTimer hook). Then one
long ``qp`` run records the resident memory. Writes JSON, prints a table, optionally a Markdown
file with the table and the machine. Every compiled size a loop can reach is compiled (or loaded
from the disk cache) before its timed steps, and the JSON records that none was compiled inside.
At the reference size a third loop, ``qp_arm``, runs qp with the same modules on a carrier arm
(the 7-joint Franka Panda, its flange from Pinocchio at every step), interleaved with
the others (``arm`` in the JSON: its median against the same target, and against qp).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from command import command_line  # noqa: E402
from scenario import Loop, make_arm_robot, make_chambers_robot, make_robot  # noqa: E402

import flexopt  # noqa: E402
from flexopt.compiled import compilations  # noqa: E402
from flexopt.control.timing import StepTimer  # noqa: E402

CONTROLLERS = ("qp", "pinv")
#: The loops a name stands for: a controller and its settings. ``qp_vm`` (the reference size
#: only) is qp with the same step functions run by CasADi's virtual machine instead of as C, to
#: measure what the compilation buys in the same run.
#: ``qp_explored`` (the reference size only) is qp with the explored-space rule on and 10 000
#: explored samples (the nearest-point index, not the QP, is what grows with them).
VARIANTS = {"qp": ("qp", {}), "pinv": ("pinv", {}), "qp_vm": ("qp", {"compiled": False}),
            "qp_explored": ("qp", {"explored_rule": True, "explored": 10_000}), "qp_arm": ("qp", {}),
            "qp_chambers": ("qp", {})}
#: Loops on another robot than make_robot's: ``qp_arm`` is qp with the same modules on the 7-joint
#: Franka Panda, interleaved with qp on the ideal carrier to compare them in one run;
#: ``qp_chambers`` is qp on the same modules with their three chambers a module (the chamber rows
#: instead of the bending polygons, benchmarks/chambers.py).
ROBOTS = {"qp_arm": make_arm_robot, "qp_chambers": make_chambers_robot}
#: The sizes swept: M at K = 32, and K at M = 3 (the reference size is M = 3, K = 32).
MODULES = (2, 3, 4, 6, 8)
COMPONENTS = (8, 32, 128, 256)
REFERENCE = (3, 32)
#: Parts of a step: the kinematics and the learned reference (GMR and LQR: "model"), the tasks
#: and limits ("tasks"), the QP build and solve (or the pseudo-inverses), the result and the
#: model update.
PARTS = ("model", "tasks", "qp_build", "qp_solve", "pinv", "result", "model_update")
TABLE_PARTS = ("model", "tasks", "qp_build", "qp_solve", "result", "model_update")
#: The step's targets at the reference size (us) and the qp / pinv ratio of medians.
TARGET_MEDIAN_US, TARGET_P99_US, TARGET_RATIO = 500.0, 1500.0, 1.5


#: The --arm-only run: the reference size alone.
REFERENCE_SIZE = f"{REFERENCE[0]}x{REFERENCE[1]}"


def sizes(spec: str | None = None) -> list[tuple[int, int]]:
    """Every (M, K) of the two sweeps, once each; or those of ``spec`` ("3x32,2x8": MxK pairs,
    which must include the reference size)."""
    if spec:
        out = [tuple(int(v) for v in item.split("x")) for item in spec.split(",")]
        if REFERENCE not in out:
            raise SystemExit(f"--sizes must include the reference size {REFERENCE[0]}x{REFERENCE[1]}")
        return out
    out = [(m, REFERENCE[1]) for m in MODULES]
    out += [(REFERENCE[0], k) for k in COMPONENTS if (REFERENCE[0], k) not in out]
    return out


def stats(ns: list[int] | np.ndarray) -> dict[str, float]:
    """median, p99, mean and max of durations given in ns, in us."""
    us = np.asarray(ns, dtype=float) / 1e3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "max_us": float(np.max(us))}


def inside(loop: Loop) -> bool:
    """Whether the robot is inside the patient: base inside, or the trocar constraint active."""
    robot, q = loop.robot, loop.q
    # the base's distance from the trocar is the insertion, on any carrier (and with any library
    # that benchmarks/ab.py runs this code with)
    return bool(robot.distance_from_trocar(q, 0.0) > 0 or robot.layout.tip_distance(q) > 0)


def arm_joints(robot: flexopt.Robot) -> int:
    """How many arm joints carry the robot (0 on the ideal carrier, and with a library that has no
    carrier arms, which benchmarks/ab.py may run this code with)."""
    return 0 if "insertion" in robot.layout.carrier else robot.layout.n_carrier


def bench_size(modules: int, components: int, warmup: int, steps: int,
               names: tuple[str, ...] = CONTROLLERS) -> dict:
    """Interleaved loops of one size (``names`` from VARIANTS, on make_robot's robot unless ROBOTS
    gives another): per-step totals and parts."""
    robot = make_robot(modules)
    loops = {name: Loop(VARIANTS[name][0], ROBOTS[name](modules) if name in ROBOTS else robot, components,
                        **VARIANTS[name][1]) for name in names}
    timers = {name: StepTimer() for name in names}
    for name in names:
        loops[name].ctrl.timer = timers[name]
    total = {name: [] for name in names}
    builds = compilations()
    parts = {name: {p: [] for p in PARTS} for name in names}
    statuses = {name: {} for name in names}
    n_inside = {name: 0 for name in names}
    for i in range(warmup + steps):
        shift = i % len(names)  # which loop goes first turns round
        for name in names[shift:] + names[:shift]:
            loop, timer = loops[name], timers[name]
            timer.take()
            timer.start()
            t0 = time.perf_counter_ns()
            result = loop.step()
            elapsed = time.perf_counter_ns() - t0
            laps = timer.take()
            if i < warmup:
                continue
            total[name].append(elapsed)
            for p in PARTS:
                parts[name][p].append(laps.get(p, 0))
            statuses[name][result.status] = statuses[name].get(result.status, 0) + 1
            n_inside[name] += inside(loop)
    out = {"modules": modules, "components": components, "steps": steps, "warmup": warmup,
           "compilations_while_timing": compilations() - builds}
    for name in names:
        ctrl = loops[name].ctrl
        out[name] = {
            "total": stats(total[name]),
            "parts": {p: stats(v) for p, v in parts[name].items() if any(v)},
            "status": statuses[name],
            "inside_fraction": n_inside[name] / steps,
            "components_at_end": ctrl.model.n_components,
            "joints": arm_joints(loops[name].robot),
        }
    if "pinv" in out:
        out["ratio_qp_pinv_median"] = out["qp"]["total"]["median_us"] / out["pinv"]["total"]["median_us"]
        out["ratio_qp_pinv_p99"] = out["qp"]["total"]["p99_us"] / out["pinv"]["total"]["p99_us"]
    if "qp_chambers" in out:
        out["ratio_chambers_box_median"] = out["qp_chambers"]["total"]["median_us"] / out["qp"]["total"]["median_us"]
    if "qp_vm" in out:
        out["speedup_compiled_median"] = out["qp_vm"]["total"]["median_us"] / out["qp"]["total"]["median_us"]
    if "qp_explored" in out:
        out["ratio_explored_qp_median"] = out["qp_explored"]["total"]["median_us"] / out["qp"]["total"]["median_us"]
    if "qp_arm" in out:
        out["ratio_arm_ideal_median"] = out["qp_arm"]["total"]["median_us"] / out["qp"]["total"]["median_us"]
    return out


def growth(results: list[dict]) -> dict:
    """Whether the qp median grows at most linearly: t(M) / t(M_min) <= M / M_min along the M
    sweep, and t(K) / t(K_min) <= K / K_min along the K sweep (the worst ratio of the two sides
    is reported; <= 1 is at most linear)."""
    out = {}
    for axis, fixed, key in (("modules", ("components", REFERENCE[1]), "M"),
                             ("components", ("modules", REFERENCE[0]), "K")):
        sweep = sorted((r[axis], r["qp"]["total"]["median_us"]) for r in results if r[fixed[0]] == fixed[1])
        if len(sweep) < 2:
            continue
        (x0, t0), rest = sweep[0], sweep[1:]
        worst = max((t / t0) / (x / x0) for x, t in rest)
        out[f"growth_{key}"] = worst
        out[f"linear_in_{key}_met"] = worst <= 1.0
    return out


def rss_mb() -> float:
    """Current resident set size, MB (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except OSError:
        return peak_rss_mb()


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2 ** 20 if sys.platform == "darwin" else peak / 2 ** 10  # bytes vs KiB


def bench_memory(steps: int, every: int) -> dict:
    """A long ``qp`` run at the reference size: RSS every ``every`` steps, its growth per 10k
    steps (least-squares slope over the second half, after caches and the model have settled)."""
    loop = Loop("qp", make_robot(REFERENCE[0]), REFERENCE[1])
    samples = [(0, rss_mb())]
    for i in range(1, steps + 1):
        loop.step()  # the StepResult is dropped: no log is kept, so memory must stay flat
        if i % every == 0:
            samples.append((i, rss_mb()))
    s = np.array(samples)
    late = s[len(s) // 2:]
    slope = float(np.polyfit(late[:, 0], late[:, 1], 1)[0]) if len(late) >= 2 else 0.0
    return {"steps": steps, "controller": "qp", "modules": REFERENCE[0], "components": REFERENCE[1],
            "peak_rss_mb": peak_rss_mb(), "rss_start_mb": float(s[0, 1]), "rss_end_mb": float(s[-1, 1]),
            "rss_growth_mb_per_10k_steps": slope * 1e4,
            "components_at_end": loop.ctrl.model.n_components,
            "samples": [[int(a), float(b)] for a, b in samples]}


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import casadi
    import daqp  # noqa: F401
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__, "casadi": casadi.__version__,
            "flexopt": flexopt.__version__}


def table(result: dict) -> str:
    """The printed summary: machine, sweep table, parts at the reference size, memory."""
    m = result["machine"]
    lines = [f"Machine: {m['nproc']} cores, {m['cpu']}, Python {m['python']}, numpy {m['numpy']}, "
             f"casadi {m['casadi']}",
             f"Steps per size: {result['settings']['steps']} per controller after "
             f"{result['settings']['warmup']} warm-up, qp and pinv interleaved; times in us.", "",
             "| M | K | qp median | qp p99 | pinv median | pinv p99 | qp/pinv | "
             "qp: " + " | ".join(p.replace("_", " ") for p in TABLE_PARTS) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(TABLE_PARTS)]
    for r in result["sizes"]:
        qp, pv = r["qp"], r["pinv"]
        med = [qp["parts"].get(p, {}).get("median_us", 0.0) for p in TABLE_PARTS]
        lines.append(f"| {r['modules']} | {r['components']} | {qp['total']['median_us']:.0f} | "
                     f"{qp['total']['p99_us']:.0f} | {pv['total']['median_us']:.0f} | "
                     f"{pv['total']['p99_us']:.0f} | {r['ratio_qp_pinv_median']:.2f} | "
                     + " | ".join(f"{x:.0f}" for x in med) + " |")
    ref = next(r for r in result["sizes"] if (r["modules"], r["components"]) == REFERENCE)
    names = [name for name in VARIANTS if name in ref]
    lines += ["", f"Parts at M = {REFERENCE[0]}, K = {REFERENCE[1]} (median / p99, us; qp_vm: qp with "
              "compiled=False, the same functions in CasADi's virtual machine, interleaved in the same run):", "",
              "| part | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for p in ("total",) + PARTS:
        if p != "total" and not any(p in ref[name]["parts"] for name in names):
            continue
        cells = []
        for name in names:
            s = ref[name]["total"] if p == "total" else ref[name]["parts"].get(p)
            cells.append(f"{s['median_us']:.1f} / {s['p99_us']:.1f}" if s else "-")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    if "speedup_compiled_median" in ref:
        lines += ["", f"Compiled step against the virtual machine (qp, medians, same run): "
                  f"{ref['speedup_compiled_median']:.1f}x."]
    mem = result["memory"]
    lines += ["", f"Memory ({mem['steps']} qp steps at M = {mem['modules']}, K = {mem['components']}): "
              f"peak RSS {mem['peak_rss_mb']:.1f} MB, growth {mem['rss_growth_mb_per_10k_steps']:+.3f} "
              f"MB per 10k steps (RSS {mem['rss_start_mb']:.1f} -> {mem['rss_end_mb']:.1f} MB)."]
    t = result["targets"]
    lines += ["", f"Targets at M = {REFERENCE[0]}, K <= 64: qp median {t['qp_median_us']:.0f} us "
              f"(<= {TARGET_MEDIAN_US:.0f}: {'met' if t['median_met'] else 'NOT met'}), p99 "
              f"{t['qp_p99_us']:.0f} us (<= {TARGET_P99_US:.0f}: {'met' if t['p99_met'] else 'NOT met'}), "
              f"qp/pinv {t['ratio']:.2f} (<= {TARGET_RATIO}: {'met' if t['ratio_met'] else 'NOT met'})."]
    lines.append(arm_line(result["arm"], ref))
    builds = sum(r["compilations_while_timing"] for r in result["sizes"])
    lines.append(f"Compilations inside the timed loops: {builds} (every size compiled or loaded beforehand).")
    for key in ("M", "K"):
        if f"growth_{key}" in t:
            lines.append(f"Growth in {key}: worst (t / t_min) / ({key} / {key}_min) = {t[f'growth_{key}']:.2f} "
                         f"(<= 1 is at most linear: {'met' if t[f'linear_in_{key}_met'] else 'NOT met'}).")
    return "\n".join(lines)


def bench_pinocchio(calls: int) -> dict[str, float]:
    """The arm's own part of a step: Arm.frames (one Pinocchio pass, the flange's pose and
    Jacobian, the watched heights, packed), timed alone at poses of the benchmark's arm loop."""
    robot = make_arm_robot(REFERENCE[0])
    arm, rng = robot.arm, np.random.default_rng(0)
    poses = robot.initial_configuration()[:arm.n_joints] + rng.normal(0.0, 0.05, (calls, arm.n_joints))
    times = []
    for q in poses:  # each pose new: no cached frames
        t0 = time.perf_counter_ns()
        arm.frames(q)
        times.append(time.perf_counter_ns() - t0)
    return stats(times)


def arm_name() -> str:
    """The carrier arm of the arm part."""
    return flexopt.load_robot("stiff-flop-2-panda").spec.carrier.arm


def arm_line(arm: dict, ref: dict) -> str:
    """One line on qp on the carrier arm at the reference size, against qp on the ideal carrier
    interleaved with it."""
    return (f"On a carrier arm ({arm['arm']}, {arm['joints']} joints) at M = {ref['modules']}, "
            f"K = {ref['components']}: qp median {arm['median_us']:.0f} us, p99 {arm['p99_us']:.0f} us "
            f"(median <= {TARGET_MEDIAN_US:.0f}: {'met' if arm['median_met'] else 'NOT met'}), "
            f"{arm['ratio_to_ideal']:.2f}x qp on the ideal carrier in the same run; statuses "
            f"{ref['qp_arm']['status']}; the arm's Pinocchio pass alone (Arm.frames): median "
            f"{arm['pinocchio']['median_us']:.1f} us.")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (about a minute)")
    parser.add_argument("--out", type=Path, help="write the results as JSON to this file")
    parser.add_argument("--markdown", type=Path, help="write the table and the machine as Markdown")
    parser.add_argument("--steps", type=int, help="timed steps per controller and size")
    parser.add_argument("--warmup", type=int, help="untimed steps before them")
    parser.add_argument("--memory-steps", type=int, help="steps of the long memory run")
    parser.add_argument("--sizes", help="only these MxK sizes, e.g. 3x32,2x8 (default: both sweeps)")
    parser.add_argument("--arm-only", action="store_true",
                        help="only the reference size, with qp on the carrier arm (a quick check of the arm's target)")
    args = parser.parse_args(argv)
    steps = args.steps or (400 if args.quick else 3000)
    warmup = args.warmup if args.warmup is not None else (50 if args.quick else 200)
    mem_steps = args.memory_steps or (4000 if args.quick else 30000)
    started = time.perf_counter()
    results = []
    # the reference size's extra loops (--arm-only: the arm's alone)
    extra = ("qp_arm",) if args.arm_only else ("qp_vm", "qp_explored", "qp_arm")
    for modules, components in sizes(REFERENCE_SIZE if args.arm_only else args.sizes):
        names = CONTROLLERS + (extra if (modules, components) == REFERENCE else ())
        r = bench_size(modules, components, warmup, steps, names)
        results.append(r)
        print(f"M={modules} K={components}: qp {r['qp']['total']['median_us']:.0f} us, "
              f"pinv {r['pinv']['total']['median_us']:.0f} us", file=sys.stderr, flush=True)
    ref = next(r for r in results if (r["modules"], r["components"]) == REFERENCE)
    arm = {"arm": arm_name(), "joints": ref["qp_arm"]["joints"], "median_us": ref["qp_arm"]["total"]["median_us"],
           "p99_us": ref["qp_arm"]["total"]["p99_us"], "ratio_to_ideal": ref["ratio_arm_ideal_median"]}
    arm.update(median_met=arm["median_us"] <= TARGET_MEDIAN_US, pinocchio=bench_pinocchio(steps))
    print(arm_line(arm, ref), file=sys.stderr, flush=True)
    if args.arm_only:
        out = {"command": command_line(argv), "machine": machine(), "settings": {"steps": steps, "warmup": warmup, "dt_s": 0.01},
               "sizes": results, "arm": arm, "wall_time_s": time.perf_counter() - started}
        if args.out:
            args.out.write_text(json.dumps(out, indent=1))
        return out
    memory = bench_memory(mem_steps, max(1, mem_steps // 20))
    targets = {"qp_median_us": ref["qp"]["total"]["median_us"], "qp_p99_us": ref["qp"]["total"]["p99_us"],
               "ratio": ref["ratio_qp_pinv_median"]}
    if "qp_explored" in ref:
        targets["qp_explored_median_us"] = ref["qp_explored"]["total"]["median_us"]
        targets["explored_median_met"] = targets["qp_explored_median_us"] <= TARGET_MEDIAN_US
    targets.update(median_met=targets["qp_median_us"] <= TARGET_MEDIAN_US,
                   p99_met=targets["qp_p99_us"] <= TARGET_P99_US, ratio_met=targets["ratio"] <= TARGET_RATIO)
    targets.update(growth(results))
    out = {"command": command_line(argv), "machine": machine(),
           "settings": {"steps": steps, "warmup": warmup, "quick": args.quick, "dt_s": 0.01,
                        "reference": {"modules": REFERENCE[0], "components": REFERENCE[1]}},
           "sizes": results, "arm": arm, "memory": memory, "targets": targets,
           "wall_time_s": time.perf_counter() - started}
    text = table(out)
    print(text)
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))
    if args.markdown:
        args.markdown.write_text("# Step-latency benchmark\n\nProduced by `python benchmarks/run.py "
                                 + " ".join(a for a in (argv if argv is not None else sys.argv[1:])
                                            if not a.startswith("--markdown") and a != str(args.markdown))
                                 + "`.\n\n" + text + "\n")
    return out


if __name__ == "__main__":
    main()
