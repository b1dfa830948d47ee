"""Commands of many runs: ``flexopt compare`` (controllers side by side on one scene, over seeds
and --set sweeps) and ``flexopt montecarlo`` (every controller on seeded random scenes)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError
from .options import Command, check_envelope, controller_names, parse_settings, plant_options, with_plant


def register(command: Command) -> None:
    """Add the ``compare`` and ``montecarlo`` commands."""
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
    plant_options(p)
    p.set_defaults(func=_compare)
    p = command("montecarlo", "every controller on the same seeded random scenes, in parallel")
    p.add_argument("--trials", type=int, default=20, help="random scenes per robot")
    p.add_argument("--family", default="corner", choices=("corner", "corridor", "hook"),
                   help="the scene family: corner (an organ on each side of a corner), corridor "
                        "(a narrow corridor around an organ ahead: flexopt.sim.scenegen.corridor_scene) "
                        "or hook (the tip past an organ, then hooking back around it by 90 to 180 degrees: "
                        "flexopt.sim.scenegen.hook_scene)")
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
    p.set_defaults(func=_montecarlo)


def _montecarlo(args: argparse.Namespace) -> None:
    from .. import outputs
    from ..robot import available_models, load_spec
    from ..sim.montecarlo import check_retract_speed, format_retraction, format_summary, montecarlo, write_montecarlo

    robots = [r.strip() for r in args.robots.split(",") if r.strip()] if args.robots else available_models()
    for r in robots:
        load_spec(r)  # an unknown model fails here, in one line, before any work
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    controllers = controller_names(args.controllers)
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


def _compare(args: argparse.Namespace) -> None:
    from .. import outputs
    from ..sim import load_problem
    from ..sim.compare import compare, format_table, variants, write_comparison

    problem = with_plant(load_problem(args.problem), args)
    controllers = controller_names(args.controllers)
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {args.trials}")
    sweeps = parse_settings(args.set, sweep=True)
    check_envelope(problem, variants(sweeps), args.trials)
    out = outputs.prepare(Path(args.out or f"runs/{problem.name}-compare"), "compare", args.force)
    runs = None if args.no_plot else out / "runs"
    result = compare(problem, controllers, args.trials, sweeps, args.jobs, runs_dir=runs, phase=args.phase)
    write_comparison(result, out)
    scope = f", phase {args.phase}" if args.phase else ""
    print(f"{problem.name}: {args.trials} trial(s) per controller{scope}")
    print(format_table(result["summary"]))
    print(f"written {out}/comparison.json, {out}/comparison.md")
    if runs is not None:
        from ..viz import plot_comparison

        figures = plot_comparison(result, runs, out, spec=problem.robot, base_settings=problem.controller)
        print(f"written {', '.join(str(f) for f in figures)}; the trial-0 runs in {runs}/ "
              f"(flexopt plot {runs}/CONTROLLER)")
