"""The ``flexopt`` command line. Errors a user can fix print as one line and exit with status 2."""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from .errors import ConfigError, FlexoptError


def _cmd_robot(args: argparse.Namespace) -> None:
    from .robot import load_robot

    robot = load_robot(args.model)
    q = robot.initial_configuration()
    spec = robot.spec
    print(f"{spec.name}: {robot.n_modules} modules, n_dof = {robot.n_dof}, radius {robot.radius * 1e3:.1f} mm, "
          f"L0 {robot.rest_length * 1e3:.1f} mm, L in [{robot.rest_length * 1e3:.1f}, {robot.max_length * 1e3:.1f}] mm, "
          f"|theta| <= {robot.max_bending:.2f} rad, insertion {spec.insertion} m, pivot <= {spec.pivot} rad")
    print("initial configuration q0 =", np.array2string(q, precision=4))
    sigma = np.arange(robot.n_modules + 1.0)
    pts = robot.point(q, sigma)
    dist = robot.distance_from_trocar(q, sigma)
    print(f"{'sigma':>6} {'x [mm]':>9} {'y [mm]':>9} {'z [mm]':>9} {'s from trocar [mm]':>19}")
    for sg, p, d in zip(sigma, pts, dist):
        print(f"{sg:6.1f} {p[0] * 1e3:9.2f} {p[1] * 1e3:9.2f} {p[2] * 1e3:9.2f} {d * 1e3:19.2f}")
    jac = robot.point_jacobian(q, float(robot.n_modules))
    print(f"tip Jacobian rank at q0: {np.linalg.matrix_rank(jac)} (of 3), "
          f"smallest singular value {np.linalg.svd(jac, compute_uv=False)[-1]:.4f} m")


def _parse_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        raise ConfigError(f"--set: cannot read the value {text!r}") from None


def _settings(pairs: Sequence[str], sweep: bool) -> dict[str, Any]:
    """--set key=value (or key=v1,v2,... to sweep) into a mapping of controller settings."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set takes key=value, got {pair!r}")
        if sweep and not value.lstrip().startswith("["):
            out[key] = [_parse_value(v) for v in value.split(",")]
        else:
            out[key] = [_parse_value(value)] if sweep else _parse_value(value)
    return out


def _summary(metrics: dict[str, Any]) -> str:
    def mm(x):
        return "-" if x is None else f"{1e3 * x:.1f} mm"

    lr = metrics.get("length_ratio") or {}
    rt = metrics["retraction"]
    lines = [
        f"{metrics['problem']} with {metrics['controller']}: {metrics['steps']} steps",
        f"  collisions        {metrics['collision_steps']} steps ({100 * metrics['collision_fraction']:.1f} %)",
        f"  clearance         min {mm(metrics['min_clearance'])}, mean {mm(metrics['mean_clearance'])}",
        f"  length ratio      mean {lr.get('mean', float('nan')):.2f}, range [{lr.get('min', float('nan')):.2f}, "
        f"{lr.get('max', float('nan')):.2f}]; steps at a length limit {metrics['length_out_of_range_steps']}",
        f"  limit requests    {metrics['limit_requests']}",
        f"  tip error         rms {1e3 * metrics['tip_error']['rms']:.3f} mm, max {1e3 * metrics['tip_error']['max']:.3f} mm",
        f"  trocar error max  {1e3 * metrics['trocar_error_max']:.3f} mm",
        f"  step time         median {metrics['step_time_ms']['median']:.2f} ms, p99 {metrics['step_time_ms']['p99']:.2f} ms",
        f"  fallbacks         tip scaled {metrics['tip_scaled_steps']}, trocar relaxed {metrics['trocar_relaxed_steps']}, "
        f"tube slack {metrics['tube_slack_steps']} steps",
    ]
    if "retract" in " ".join(metrics["phases"]):
        lines.append(f"  retraction        done {rt['done']}, success {rt['success']}, min clearance {mm(rt['min_clearance'])}")
    return "\n".join(lines)


def _cmd_run(args: argparse.Namespace) -> int:
    from .sim import Simulation, load_problem
    from .sim.checkpoint import CHECKPOINT, resume, save_checkpoint
    from .sim.metrics import write_run

    problem = load_problem(args.problem)
    if args.checkpoint_every < 0:
        raise ConfigError(f"--checkpoint-every must be >= 0 steps, got {args.checkpoint_every}")
    overrides = _settings(args.set, sweep=False)
    out = Path(args.out or args.resume or f"runs/{problem.name}-{args.controller}")
    if args.resume:
        sim = resume(Path(args.resume) / CHECKPOINT, problem, args.controller, overrides)
        print(f"resumed {args.resume}/{CHECKPOINT} at step {sim.steps}")
    else:
        sim = Simulation(problem, args.controller, overrides)
    checkpoint = out / CHECKPOINT
    every = args.checkpoint_every

    def on_step(s: Simulation) -> None:
        if every and s.steps % every == 0:
            save_checkpoint(s, checkpoint)
        if stop.signal is not None:
            raise _Stopped()

    stop = _StopOnSignal()
    try:
        with stop:
            record = sim.run(on_step)
    except _Stopped:
        # stopped between two steps: the state is whole, so the checkpoint loses no step
        save_checkpoint(sim, checkpoint)
        print(f"flexopt: stopped by signal {stop.signal} at step {sim.steps}; {checkpoint} written; "
              f"continue with --resume {out}", file=sys.stderr)
        return 128 + stop.signal
    save_checkpoint(sim, checkpoint)
    metrics = write_run(record, out)
    print(_summary(metrics))
    print(f"  written           {out}/trajectory.npz, {out}/metrics.json, {checkpoint}")
    if args.plot:
        _plot(out, out, spec=problem.robot, settings=record.settings)
    return 0


class _Stopped(Exception):
    """Raised between two steps after SIGINT or SIGTERM."""


class _StopOnSignal:
    """While active, SIGINT and SIGTERM only record the signal; the run stops at the end of the
    current step (a signal in the middle of a step would leave a half-updated state)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> "_StopOnSignal":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.signal = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _controllers(text: str) -> list[str]:
    """--controllers a,b,c: names checked against the known controllers."""
    from .control import CONTROLLERS

    names = [c.strip() for c in text.split(",") if c.strip()]
    for c in names:
        if c not in CONTROLLERS:
            raise ConfigError(f"--controllers: unknown controller {c!r}; choose from {', '.join(CONTROLLERS)}")
    if not names:
        raise ConfigError("--controllers: name at least one controller")
    return names


def _cmd_montecarlo(args: argparse.Namespace) -> None:
    from .robot import available_models, load_spec
    from .sim.montecarlo import format_summary, montecarlo, write_montecarlo

    robots = [r.strip() for r in args.robots.split(",") if r.strip()] if args.robots else available_models()
    for r in robots:
        load_spec(r)  # an unknown model fails here, in one line, before any work
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    result = montecarlo(robots, _controllers(args.controllers), args.trials, args.jobs,
                        scheduler=args.scheduler)
    out = Path(args.out or "runs/montecarlo")
    write_montecarlo(result, out)
    print(f"{args.trials} random scenes per robot, {result['seconds']:.0f} s")
    print(format_summary(result))
    print(f"written {out}/montecarlo.json, {out}/montecarlo.md")


def _cmd_compare(args: argparse.Namespace) -> None:
    from .sim import load_problem
    from .sim.compare import compare, format_table, write_comparison

    problem = load_problem(args.problem)
    controllers = _controllers(args.controllers)
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    out = Path(args.out or f"runs/{problem.name}-compare")
    runs = None if args.no_plot else out / "runs"
    result = compare(problem, controllers, args.trials, _settings(args.set, sweep=True), args.jobs,
                     runs_dir=runs, phase=args.phase)
    write_comparison(result, out)
    scope = f", phase {args.phase}" if args.phase else ""
    print(f"{problem.name}: {args.trials} trial(s) per controller{scope}")
    print(format_table(result["summary"]))
    print(f"written {out}/comparison.json, {out}/comparison.md")
    if runs is not None:
        from .viz import plot_comparison

        figures = plot_comparison(result, runs, out, spec=problem.robot, base_settings=problem.controller)
        print(f"written {', '.join(str(f) for f in figures)}; the trial-0 runs in {runs}/ "
              f"(flexopt plot {runs}/CONTROLLER)")


def _plot(run_dir: Path, out: Path, **kw: Any) -> None:
    from .viz import plot_run

    for path in plot_run(run_dir, out, **kw):
        print(f"  written           {path}")


def _cmd_plot(args: argparse.Namespace) -> None:
    from .robot import load_spec

    spec = load_spec(args.model) if args.model else None
    _plot(Path(args.run_dir), Path(args.out or args.run_dir), html=not args.no_html, animate=args.animate,
          spec=spec)


def _cmd_export(args: argparse.Namespace) -> None:
    from .sim.export import export_csv

    if not args.csv:
        raise ConfigError("export: name a format (--csv)")
    print(f"written {export_csv(args.run_dir, args.out)}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexopt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("robot", help="print the kinematics of a robot model at its initial configuration")
    p.add_argument("model", help="a model name from models/ or a path to a model file")
    p.set_defaults(func=_cmd_robot)
    p = sub.add_parser("run", help="run a controller on a scene; print and write its results")
    p.add_argument("problem", help="a problem name from problems/ or a path to a problem file")
    p.add_argument("--controller", default="qp", help="qp (default), pinv, closest or ik")
    p.add_argument("--out", help="output folder (default runs/PROBLEM-CONTROLLER)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a controller setting (repeatable)")
    p.add_argument("--checkpoint-every", type=int, default=100, metavar="N",
                   help="write OUT/checkpoint.npz every N steps (default 100; 0: only at exit)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the run from DIR/checkpoint.npz (same problem, controller and --set); "
                        "results go to DIR unless --out is given")
    p.add_argument("--plot", action="store_true", help="write the figures of flexopt plot into the output folder")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("compare", help="run several controllers on the same scene and seeds")
    p.add_argument("problem", help="a problem name from problems/ or a path to a problem file")
    p.add_argument("--controllers", default="qp,pinv,closest,ik")
    p.add_argument("--trials", type=int, default=1, help="seeds of the random phases per controller")
    p.add_argument("--phase", help="summarise one phase only, e.g. 3-random (names as in metrics.json)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib; -1 = all cores)")
    p.add_argument("--out", help="output folder (default runs/PROBLEM-compare)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                   help="sweep a controller setting over values (repeatable)")
    p.add_argument("--no-plot", action="store_true",
                   help="skip the side-by-side figures and the trial-0 runs kept for them (OUT/runs/)")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("montecarlo", help="every controller on the same seeded random scenes, in parallel")
    p.add_argument("--trials", type=int, default=20, help="random scenes per robot")
    p.add_argument("--robots", help="comma-separated model names (default: every shipped model)")
    p.add_argument("--controllers", default="qp,pinv,closest,ik")
    p.add_argument("--jobs", type=int, default=-1, help="parallel processes (joblib; default all cores)")
    p.add_argument("--out", help="output folder (default runs/montecarlo)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the trials on a Dask cluster: its scheduler's address (tcp://HOST:8786), "
                        "or 'local' for a LocalCluster of --jobs workers here; same seeds, same result")
    p.set_defaults(func=_cmd_montecarlo)
    p = sub.add_parser("plot", help="figures of a saved run: PNGs, view.html, optionally a GIF")
    p.add_argument("run_dir", help="a run folder (trajectory.npz, metrics.json)")
    p.add_argument("--out", help="output folder (default: the run folder)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif (slower: ~10 s)")
    p.add_argument("--no-html", action="store_true", help="skip view.html (self-contained, ~5-8 MB)")
    p.add_argument("--model", help="a robot model name or file to use instead of the one the run recorded")
    p.set_defaults(func=_cmd_plot)
    p = sub.add_parser("export", help="a saved run's per-step table as CSV (columns: flexopt/sim/export.py, README)")
    p.add_argument("run_dir", help="a run folder (trajectory.npz)")
    p.add_argument("--csv", action="store_true", help="write CSV (the only format so far)")
    p.add_argument("--out", help="output file (default RUN_DIR/trajectory.csv)")
    p.set_defaults(func=_cmd_export)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args) or 0
    except FlexoptError as exc:
        print(f"flexopt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
