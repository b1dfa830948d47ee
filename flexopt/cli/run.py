"""``flexopt run``: one controller on one scene, with checkpoints a killed run resumes from."""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from ..compiled import cache_dir, compilations, compile_seconds
from ..errors import ConfigError
from .files import plot
from .options import Command, check_envelope, parse_settings, plant_options, with_plant
from .summary import summary


def register(command: Command) -> None:
    """Add the ``run`` command."""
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
    plant_options(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from .. import outputs
    from ..sim import Simulation, load_problem
    from ..sim.checkpoint import CHECKPOINT, read_checkpoint, resume, save_checkpoint
    from ..sim.metrics import write_run
    from ..sim.problem import problem_path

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
    problem = with_plant(load_problem(args.problem), args)
    check_envelope(problem, [overrides])
    out = Path(args.out or args.resume or f"runs/{problem.name}-{controller}")
    if not args.resume or (args.out and Path(args.out).resolve() != Path(args.resume).resolve()):
        outputs.prepare(out, "run", args.force)
    run_info = {"problem_file": str(problem_path(args.problem).resolve()), "controller": controller,
                "overrides": overrides}
    if args.resume:
        sim = resume(Path(args.resume) / CHECKPOINT, problem, controller, overrides)
        print(f"resumed {args.resume}/{CHECKPOINT} at step {sim.steps}")
    else:
        try:
            sim = Simulation(problem, controller, overrides)
        except KeyboardInterrupt:  # building the controller (an actuated model compiles its step here)
            print("flexopt: interrupted before step 1, setting up the run; no checkpoint was written yet",
                  file=sys.stderr)
            return 130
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
    print(summary(metrics))
    print(f"  compiling         {compile_seconds():.1f} s ({compilations()} step functions compiled; the others "
          f"loaded from {cache_dir()})")
    print(f"  written           {out}/trajectory.npz, {out}/metrics.json, {checkpoint}")
    if args.plot:
        plot(out, out, spec=problem.robot, settings=record.settings)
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
