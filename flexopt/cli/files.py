"""Commands on saved runs and shipped files: ``flexopt plot``, ``flexopt list``, ``flexopt export``."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .options import Command


def register(command: Command) -> None:
    """Add the ``plot``, ``list`` and ``export`` commands."""
    p = command("plot", "figures of a saved run: PNGs, view.html, optionally a GIF")
    p.add_argument("run_dir", help="a run folder (trajectory.npz, metrics.json)")
    p.add_argument("--out", help="output folder (default: the run folder)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif and animation.mp4 (slower: ~10 s)")
    p.add_argument("--no-html", action="store_true", help="skip view.html (self-contained, ~5-8 MB)")
    p.add_argument("--model", help="a robot model name or file to use instead of the one the run recorded "
                                   "(default: the recorded one)")
    p.set_defaults(func=_plot)
    p = command("list", "list the shipped problems or robot models, the controller settings or the controllers")
    p.add_argument("what", choices=("problems", "robots", "settings", "controllers"), help="what to list")
    p.set_defaults(func=_list)
    p = command("export", "a saved run's per-step table as CSV (columns: flexopt/sim/export.py, README)")
    p.add_argument("run_dir", help="a run folder (trajectory.npz)")
    p.add_argument("--csv", action="store_true", help="write CSV (the only format so far)")
    p.add_argument("--out", help="output file (default RUN_DIR/trajectory.csv)")
    p.set_defaults(func=_export)


def plot(run_dir: Path, out: Path, **kw: Any) -> None:
    """Draw the run in ``run_dir`` into ``out`` (flexopt.viz.plot_run's options ``kw``), printing each file."""
    from ..viz import plot_run

    for path in plot_run(run_dir, out, **kw):
        print(f"  written           {path}")


def _plot(args: argparse.Namespace) -> None:
    from ..robot import load_spec

    spec = load_spec(args.model) if args.model else None
    plot(Path(args.run_dir), Path(args.out or args.run_dir), html=not args.no_html, animate=args.animate,
         spec=spec)


def _list(args: argparse.Namespace) -> None:
    from ..listing import print_listing

    print_listing(args.what)


def _export(args: argparse.Namespace) -> None:
    from ..sim.export import export_csv

    if not args.csv:
        raise ConfigError("export: name a format (--csv)")
    print(f"written {export_csv(args.run_dir, args.out)}")
