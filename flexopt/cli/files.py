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
    p = command("export", "a saved run as a per-step CSV table (columns: flexopt/sim/export.py) or a ROS 2 "
                          "recording, MCAP and/or rosbag2 (topics: docs/recordings.md)")
    p.add_argument("run_dir", help="a run folder (trajectory.npz)")
    p.add_argument("--csv", action="store_true", help="write the CSV table")
    p.add_argument("--out", help="the CSV table's file (default RUN_DIR/trajectory.csv)")
    p.add_argument("--mcap", metavar="FILE", help="write an MCAP file of ROS 2 messages (replaced if it exists)")
    p.add_argument("--rosbag2", metavar="DIR", help="write a rosbag2 folder (a new one)")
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

    if not (args.csv or args.mcap or args.rosbag2):
        raise ConfigError("export: name a format (--csv, --mcap FILE, --rosbag2 DIR)")
    if args.csv:
        print(f"written {export_csv(args.run_dir, args.out)}")
    if args.mcap or args.rosbag2:
        from ..ros.recording import export

        for path, count in export(args.run_dir, args.mcap, args.rosbag2).items():
            print(f"written {path} ({count} messages)")
