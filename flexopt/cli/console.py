"""``flexopt console``: the browser console of a scene, served on 127.0.0.1 until Ctrl-C."""
from __future__ import annotations

import argparse
import signal
import threading
import time

from .options import Command, check_envelope, parse_settings


def register(command: Command) -> None:
    """Add the ``console`` command."""
    p = command("console", "serve a browser console of a scene on 127.0.0.1: drag the tip target, "
                           "play, pause, reset, pick the controller, read clearance and limits")
    p.add_argument("problem", help="a problem name from problems/ or a path to a problem file: its robot, "
                                   "organs, zones, dt and controller settings (the person moves the tip in place of its tip path)")
    p.add_argument("--port", type=int, default=8080, help="the port on 127.0.0.1 to serve on (one in use is refused)")
    p.add_argument("--controller", default="qp", help="the controller to start with (qp, pinv, closest, ik, oracle)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a controller setting (repeatable; flexopt list settings)")
    p.set_defaults(func=_console)


def _console(args: argparse.Namespace) -> int:
    from ..console.server import Console, check_port
    from ..control import CONTROLLERS
    from ..errors import ConfigError
    from ..sim import load_problem

    started = time.monotonic()
    check_port("127.0.0.1", args.port)  # before the controller is built: a taken port fails at once
    if args.controller not in CONTROLLERS:
        raise ConfigError(f"--controller: unknown controller {args.controller!r}; choose one of {', '.join(CONTROLLERS)}")
    overrides = parse_settings(args.set)
    problem = load_problem(args.problem)
    check_envelope(problem, [overrides])
    print(f"building the {args.controller} controller of {problem.name} (its compiled steps load from the "
          f"disk cache; the first start on a machine compiles them, about 10 s more) ...", flush=True)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with Console(problem, args.port, args.controller, overrides) as console:
            print(f"flexopt console: {console.url} (ready in {time.monotonic() - started:.1f} s; Ctrl-C to stop)",
                  flush=True)
            stop.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("flexopt console: stopped", flush=True)
    return 0
