"""The ``flexopt`` command line. Errors a user can fix print as one line and exit with status 2."""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from .errors import ConfigError, FlexoptError
from .validation import parse_yaml


def _cmd_robot(args: argparse.Namespace) -> None:
    from .robot import load_robot

    robot = load_robot(args.model)
    q = robot.initial_configuration()
    spec = robot.spec
    carrier = (f"insertion {spec.insertion} m, pivot <= {spec.pivot} rad" if robot.arm is None
               else f"on the arm {spec.carrier.arm!r}")
    print(f"{spec.name}: {robot.n_modules} modules, n_dof = {robot.n_dof}, radius {robot.radius * 1e3:.1f} mm, "
          f"L0 {robot.rest_length * 1e3:.1f} mm, L in [{robot.rest_length * 1e3:.1f}, {robot.max_length * 1e3:.1f}] mm, "
          f"|theta| <= {robot.max_bending:.2f} rad, {carrier}")
    if robot.arm is not None:
        _describe_arm(robot, q)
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


def _describe_arm(robot: Any, q: np.ndarray) -> None:
    """The carrier arm of ``robot``: its URDF, base, shaft and each joint's limits and start."""
    arm, carrier = robot.arm, robot.spec.carrier
    rpy = ", ".join(f"{v:.4g}" for v in carrier.base_rotation)
    print(f"carrier arm {carrier.arm} ({arm.n_joints} joints, URDF {carrier.urdf}), flange {carrier.flange}, "
          f"shaft {arm.shaft_length * 1e3:.1f} mm; base at {list(carrier.base_position)} m, rpy [{rpy}] rad "
          f"in the trocar frame")
    print(f"{'joint':>16} {'lower [rad]':>12} {'upper [rad]':>12} {'speed [rad/s]':>14} {'q0 [rad]':>10}")
    for name, lo, hi, v, x in zip(arm.joint_names, arm.lower, arm.upper, arm.velocity, q[robot.layout.arm_joints]):
        print(f"{name:>16} {lo:12.4f} {hi:12.4f} {v:14.3f} {x:10.4f}")
    frames = arm.frames(q[robot.layout.arm_joints])
    print(f"flange at q0: {np.array2string(frames.p * 1e3, precision=2)} mm, shaft axis "
          f"{np.array2string(frames.R[:, 2], precision=4)}; the shaft's line passes "
          f"{arm.rcm_error(q[robot.layout.arm_joints]) * 1e3:.2g} mm from the port")


def _parse_value(text: str) -> Any:
    try:
        return parse_yaml(text)
    except yaml.YAMLError:
        raise ConfigError(f"--set: cannot read the value {text!r}") from None


def parse_settings(pairs: Sequence[str], sweep: bool = False) -> dict[str, Any]:
    """--set key=value (or key=v1,v2,... to sweep) into a mapping of controller settings, each
    value validated here so that a bad one is blamed on the command line (``--set R=abc: ...``),
    not on the problem file (ConfigError). Shared with the benchmark scripts that take --set."""
    from .control import ControllerSettings

    out: dict[str, Any] = {}
    for pair in pairs:
        key, value = _split("--set", pair)
        if sweep and not value.lstrip().startswith("["):
            out[key] = [_parse_value(v) for v in value.split(",")]
        else:
            out[key] = [_parse_value(value)] if sweep else _parse_value(value)
        for v in out[key] if sweep else [out[key]]:
            ControllerSettings.from_dict({key: v}, source=f"--set {pair}")
    return out


def _with_plant(problem: Any, args: argparse.Namespace) -> Any:
    """The problem on the plant and sensing of the command line: --plant TYPE (the problem's
    plant section with that type, e.g. the rod's defaults), --plant-set and --sensing-set
    KEY=VALUE over the problem's sections (flexopt.sim.plant.settings)."""
    from .sim.plant import PlantSettings, SensingSettings

    if not (args.plant or args.plant_set or args.sensing_set):
        return problem
    plant = problem.plant.to_dict()
    if args.plant:
        plant["type"] = args.plant
    for pair in args.plant_set:
        key, value = _pair("--plant-set", pair)
        plant[key] = value
    sensing = dict(problem.sensing.to_dict()) if problem.sensing is not None else None
    for pair in args.sensing_set:
        key, value = _pair("--sensing-set", pair)
        sensing = {**(sensing or {}), key: value}
    settings = PlantSettings.from_dict(plant, "--plant-set")
    measured = SensingSettings.from_dict(sensing, "--sensing-set") if sensing is not None else None
    return problem.with_plant(settings, measured)


def _split(option: str, pair: str) -> tuple[str, str]:
    """KEY=VALUE of a command-line option as (key, the value's text)."""
    key, sep, value = pair.partition("=")
    if not sep or not key:
        raise ConfigError(f"{option} takes key=value, got {pair!r}")
    return key, value


def _pair(option: str, pair: str) -> tuple[str, Any]:
    key, value = _split(option, pair)
    return key, _parse_value(value)


def _check_envelope(problem: Any, variants: Sequence[dict[str, Any]], trials: int = 1) -> None:
    """What load_problem checks with the problem's own settings and seeds, with the --set
    variants (the control period) and every trial's seeds (the random tip motions)."""
    from .control import ControllerSettings
    from .sim.problem import check_period
    from .sim.surgeon import check_tip_path

    for v in variants:
        if v:
            settings = ControllerSettings.from_dict({**problem.controller, **v})
            shown = " ".join(f"--set {k}={x}" for k, x in v.items())
            check_period(f"{problem.source} with {shown}", problem.dt, problem.feedback_gain, settings, problem.robot)
    for trial in range(1, trials):
        check_tip_path(problem.with_seed_offset(trial))


def _mm(x: float | None, digits: int = 1) -> str:
    """A length in m as "12.3 mm", "-" for None."""
    return "-" if x is None else f"{1e3 * x:.{digits}f} mm"


def _rad(x: float | None) -> str:
    """An angle in rad, "-" for None."""
    return "-" if x is None else f"{x:.4f} rad"


def _summary(metrics: dict[str, Any]) -> str:
    lr = metrics.get("length_ratio") or {}
    rt = metrics["retraction"]
    lines = [
        f"{metrics['problem']} with {metrics['controller']}: {metrics['steps']} steps",
        f"  collisions        {metrics['collision_steps']} steps ({100 * metrics['collision_fraction']:.1f} %)",
        f"  clearance         min {_mm(metrics['min_clearance'])}, mean {_mm(metrics['mean_clearance'])}",
        f"  length ratio      mean {lr.get('mean', float('nan')):.2f}, range [{lr.get('min', float('nan')):.2f}, "
        f"{lr.get('max', float('nan')):.2f}]; steps at a length limit {metrics['length_out_of_range_steps']}",
        f"  limit requests    {metrics['limit_requests']}",
        f"  tip error         rms {1e3 * metrics['tip_error']['rms']:.3f} mm, max {1e3 * metrics['tip_error']['max']:.3f} mm",
        f"  trocar error max  {_mm(metrics['trocar_error_max'], 3)} while inside",
        f"  step time         median {metrics['step_time_ms']['median']:.2f} ms, p99 {metrics['step_time_ms']['p99']:.2f} ms",
        f"  fallbacks         tip scaled {metrics['tip_scaled_steps']}, trocar relaxed {metrics['trocar_relaxed_steps']}, "
        f"tube slack {metrics['tube_slack_steps']}, explored slack {metrics['explored_slack_steps']}, "
        f"forbidden slack {metrics['forbidden_slack_steps']} steps",
    ]
    model = metrics["model_error"]
    if model["max"] > 0:  # a rod plant, or measured with noise: the controller's model is off
        lines.append(f"  model error       mean {_mm(model['mean'])}, max {_mm(model['max'])} "
                     f"({metrics['plant']['type']} plant, {metrics['sensing']['type']} sensing)")
    if "retract" in " ".join(metrics["phases"]):
        lines.append(f"  retraction        done {rt['done']}, success {rt['success']}, min clearance {_mm(rt['min_clearance'])}")
        if "steps" in rt:  # the retraction has begun (flexopt.sim.metrics.retraction_figures)
            lines.extend(_retraction_lines(rt))
    return "\n".join(lines)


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


def _cmd_run(args: argparse.Namespace) -> int:
    from . import outputs
    from .sim import Simulation, load_problem
    from .sim.checkpoint import CHECKPOINT, read_checkpoint, resume, save_checkpoint
    from .sim.metrics import write_run
    from .sim.problem import problem_path

    if args.checkpoint_every < 0:
        raise ConfigError(f"--checkpoint-every must be >= 0 steps, got {args.checkpoint_every}")
    overrides = parse_settings(args.set)
    started: dict[str, Any] = {}
    if args.resume:
        started = read_checkpoint(Path(args.resume) / CHECKPOINT)[0].get("run") or {}
    if args.problem is None:
        if not args.resume:
            raise ConfigError("run: name a problem (or --resume DIR to continue a run)")
        if "problem_file" not in started:
            raise ConfigError(f"{args.resume}/{CHECKPOINT}: does not record its problem file (written by an "
                              f"older flexopt); name the problem: flexopt run PROBLEM --resume {args.resume}")
        args.problem = started["problem_file"]
    controller = args.controller or started.get("controller") or "qp"
    if args.resume and not args.set:
        overrides = dict(started.get("overrides") or {})
    problem = _with_plant(load_problem(args.problem), args)
    _check_envelope(problem, [overrides])
    out = Path(args.out or args.resume or f"runs/{problem.name}-{controller}")
    if not args.resume or (args.out and Path(args.out).resolve() != Path(args.resume).resolve()):
        outputs.prepare(out, "run", args.force)
    run_info = {"problem_file": str(problem_path(args.problem).resolve()), "controller": controller,
                "overrides": overrides}
    if args.resume:
        sim = resume(Path(args.resume) / CHECKPOINT, problem, controller, overrides)
        print(f"resumed {args.resume}/{CHECKPOINT} at step {sim.steps}")
    else:
        sim = Simulation(problem, controller, overrides)
    checkpoint = out / CHECKPOINT
    every = args.checkpoint_every

    def on_step(s: Simulation) -> None:
        if every and s.steps % every == 0:
            save_checkpoint(s, checkpoint, run_info)
        if stop.signal is not None:
            raise _Stopped()

    stop = _StopOnSignal()
    try:
        with stop:
            record = sim.run(on_step)
    except _Stopped:
        # stopped between two steps: the state is whole, so the checkpoint loses no step
        save_checkpoint(sim, checkpoint, run_info)
        print(f"flexopt: stopped by signal {stop.signal} at step {sim.steps}; {checkpoint} written; "
              f"continue with --resume {out}", file=sys.stderr)
        return 128 + stop.signal
    except KeyboardInterrupt:  # inside a step (a compile stopped by Ctrl-C): no checkpoint of it
        last = f"the last checkpoint is {checkpoint}; continue with --resume {out}" if checkpoint.exists() \
            else "no checkpoint was written yet"
        print(f"flexopt: interrupted in step {sim.steps + 1}; {last}", file=sys.stderr)
        return 130
    save_checkpoint(sim, checkpoint, run_info)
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
    from . import outputs
    from .robot import available_models, load_spec
    from .sim.montecarlo import check_retract_speed, format_retraction, format_summary, montecarlo, write_montecarlo

    robots = [r.strip() for r in args.robots.split(",") if r.strip()] if args.robots else available_models()
    for r in robots:
        load_spec(r)  # an unknown model fails here, in one line, before any work
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    controllers = _controllers(args.controllers)
    retract = args.retract_speed if args.retract else None
    check_retract_speed(retract)  # before the output folder is cleared
    out = outputs.prepare(Path(args.out or "runs/montecarlo"), "montecarlo", args.force)
    result = montecarlo(robots, controllers, args.trials, args.jobs, scheduler=args.scheduler, family=args.family,
                        retract=retract, retract_along=args.retract_along)
    write_montecarlo(result, out)
    ending = "" if retract is None else f", each ending with a retraction at {retract:g} m/s along the {args.retract_along} way"
    print(f"{args.trials} random {args.family} scenes per robot{ending}, {result['seconds']:.0f} s")
    print(format_summary(result))
    if retract is not None:
        print(f"\nretraction at {retract:g} m/s along the {args.retract_along} way:")
        print(format_retraction(result))
    print(f"written {out}/montecarlo.json, {out}/montecarlo.md")


def _cmd_compare(args: argparse.Namespace) -> None:
    from . import outputs
    from .sim import load_problem
    from .sim.compare import compare, format_table, variants, write_comparison

    problem = _with_plant(load_problem(args.problem), args)
    controllers = _controllers(args.controllers)
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    sweeps = parse_settings(args.set, sweep=True)
    _check_envelope(problem, variants(sweeps), args.trials)
    out = outputs.prepare(Path(args.out or f"runs/{problem.name}-compare"), "compare", args.force)
    runs = None if args.no_plot else out / "runs"
    result = compare(problem, controllers, args.trials, sweeps, args.jobs, runs_dir=runs, phase=args.phase)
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


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Options show their default, unless it is None (the help says what happens then) or a flag's."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or action.default == []:
            return action.help or ""
        return super()._get_help_string(action)


DESCRIPTION = """\
Learned, constraint-aware body control for flexible surgical robots. A simulated surgeon moves
the tip of a soft multi-module robot inserted through a trocar; flexopt learns online where the
body may go and drives the body there without breaking a hard limit. Run a controller on a scene,
compare controllers, run random scenes, and draw the results."""

EPILOG = """\
Scenes and robot models: flexopt list problems, flexopt list robots (or a path to a YAML file).
Bad input is refused in one line on stderr with exit status 2. See README.md."""


def _cmd_list(args: argparse.Namespace) -> None:
    from .listing import print_listing

    print_listing(args.what)


def _cmd_export(args: argparse.Namespace) -> None:
    from .sim.export import export_csv

    if not args.csv:
        raise ConfigError("export: name a format (--csv)")
    print(f"written {export_csv(args.run_dir, args.out)}")


def _plant_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=("kinematic", "elastica"),
                   help="the simulated robot: the controller's PCC model (kinematic) or a Cosserat rod "
                        "(elastica: 1e6 Pa, 1 g sideways, shape sensing with 0.5 mm noise and one period "
                        "of delay unless the problem or --plant-set/--sensing-set say otherwise)")
    p.add_argument("--plant-set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a plant setting, e.g. gravity=[0,0,0] (repeatable; README: Plants)")
    p.add_argument("--sensing-set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a sensing setting, e.g. noise=0 (repeatable; README: Plants)")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="flexopt", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"flexopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".", formatter_class=_Help)

    p = command("robot", "print the kinematics of a robot model at its initial configuration")
    p.add_argument("model", help="a model name from models/ or a path to a model file")
    p.set_defaults(func=_cmd_robot)
    p = command("run", "run a controller on a scene; print and write its results")
    p.add_argument("problem", nargs="?",
                   help="a problem name from problems/ or a path to a problem file (with --resume: "
                        "the checkpoint's own, unless given)")
    p.add_argument("--controller", help="qp, pinv, closest, ik or oracle (knows the organs: for comparisons) (default: qp; with --resume: the checkpoint's)")
    p.add_argument("--out", help="output folder (default: runs/PROBLEM-CONTROLLER; with --resume: DIR)")
    p.add_argument("--force", action="store_true",
                   help="replace a previous run in the output folder (its data and figures are removed first)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a controller setting (repeatable; flexopt list settings)")
    p.add_argument("--checkpoint-every", type=int, default=100, metavar="N",
                   help="write OUT/checkpoint.npz every N steps (0: only at exit)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the run from DIR/checkpoint.npz, with its problem, controller and "
                        "--set unless given; results go to DIR unless --out is given")
    p.add_argument("--plot", action="store_true", help="write the figures of flexopt plot into the output folder")
    _plant_options(p)
    p.set_defaults(func=_cmd_run)
    p = command("compare", "run several controllers on the same scene and seeds")
    p.add_argument("problem", help="a problem name from problems/ or a path to a problem file")
    p.add_argument("--controllers", default="qp,pinv,closest,ik", help="comma-separated controllers")
    p.add_argument("--trials", type=int, default=1, help="seeds of the random phases per controller")
    p.add_argument("--phase", help="summarise one phase only, e.g. 3-random (names as in metrics.json; "
                                   "default: the whole runs)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib; -1 = all cores)")
    p.add_argument("--out", help="output folder (default: runs/PROBLEM-compare)")
    p.add_argument("--force", action="store_true",
                   help="replace a previous comparison in the output folder (its files and figures are removed first)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                   help="sweep a controller setting over values (repeatable)")
    p.add_argument("--no-plot", action="store_true",
                   help="skip the side-by-side figures and the trial-0 runs kept for them (OUT/runs/)")
    _plant_options(p)
    p.set_defaults(func=_cmd_compare)
    p = command("montecarlo", "every controller on the same seeded random scenes, in parallel")
    p.add_argument("--trials", type=int, default=20, help="random scenes per robot")
    p.add_argument("--family", default="corner", choices=("corner", "corridor"),
                   help="the scene family: corner (an organ on each side of a corner) or corridor "
                        "(a narrow corridor around an organ ahead: flexopt.sim.scenegen.corridor_scene)")
    p.add_argument("--retract", action="store_true",
                   help="end every scene with the automatic retraction and report its done and success "
                        "rates (95 %% Wilson intervals), trocar relaxations and trocar error")
    p.add_argument("--retract-speed", type=float, default=0.02, metavar="M_PER_S",
                   help="the retraction's speed with --retract, m/s")
    p.add_argument("--retract-along", default="recorded", choices=("recorded", "learned"),
                   help="what the retraction follows back with --retract: the way in's configurations "
                        "(recorded, the default) or the learned path (the paper's)")
    p.add_argument("--robots", help="comma-separated model names (default: every shipped model)")
    p.add_argument("--controllers", default="qp,pinv,closest,ik", help="comma-separated controllers")
    p.add_argument("--jobs", type=int, default=-1, help="parallel processes (joblib; -1 = all cores)")
    p.add_argument("--out", help="output folder (default: runs/montecarlo)")
    p.add_argument("--force", action="store_true", help="replace a previous result in the output folder")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the trials on a Dask cluster: its scheduler's address (tcp://HOST:8786), "
                        "or 'local' for a LocalCluster of --jobs workers here; same seeds, same result")
    p.set_defaults(func=_cmd_montecarlo)
    p = command("plot", "figures of a saved run: PNGs, view.html, optionally a GIF")
    p.add_argument("run_dir", help="a run folder (trajectory.npz, metrics.json)")
    p.add_argument("--out", help="output folder (default: the run folder)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif and animation.mp4 (slower: ~10 s)")
    p.add_argument("--no-html", action="store_true", help="skip view.html (self-contained, ~5-8 MB)")
    p.add_argument("--model", help="a robot model name or file to use instead of the one the run recorded "
                                   "(default: the recorded one)")
    p.set_defaults(func=_cmd_plot)
    p = command("list", "list the shipped problems or robot models, the controller settings or the controllers")
    p.add_argument("what", choices=("problems", "robots", "settings", "controllers"), help="what to list")
    p.set_defaults(func=_cmd_list)
    p = command("export", "a saved run's per-step table as CSV (columns: flexopt/sim/export.py, README)")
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
    except KeyboardInterrupt:
        print("flexopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader (e.g. head) has gone: end quietly; stdout points at /dev/null so that the
        # interpreter's final flush does not fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a process ended by it


if __name__ == "__main__":
    sys.exit(main())
