"""A console served: the loop (flexopt.console.loop) stepping in a thread of its own, and a
viser server on 127.0.0.1 that draws it (flexopt.console.scene, flexopt.console.panel)."""
from __future__ import annotations

import socket
import threading
import time
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError
from ..sim.scene import Problem
from .loop import ConsoleLoop
from .panel import Panel
from .scene import SceneView

#: The view's redraws per second at most while the loop steps (a step is 100 per second at
#: dt = 0.01 s, more than a browser shows).
FRAMES = 30.0
#: The readouts' refreshes per second at most.
READOUTS = 5.0


def free_port(host: str = "127.0.0.1") -> int:
    """A port of ``host`` no one listens on now (the system's pick, so that parallel tests and
    scripts do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def check_port(host: str, port: int) -> None:
    """A ConfigError unless ``host:port`` can be listened on (viser would move to the next
    free port instead, and the person would be told a wrong address)."""
    if not 1 <= port <= 65535:
        raise ConfigError(f"--port must be within 1-65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        # as the server binds (asyncio): a port whose last connections are closing is free
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise ConfigError(f"--port {port}: {host}:{port} is in use ({exc.strerror}); "
                              f"choose another port") from None


class Console:
    """The console of ``problem`` on ``host:port``: :meth:`start` serves it, :meth:`close`
    stops the loop and the server. ``loop`` is the simulation it shows."""

    def __init__(self, problem: Problem, port: int, controller: str = "qp",
                 overrides: Mapping[str, Any] | None = None, host: str = "127.0.0.1"):
        try:
            import viser
        except ImportError:
            raise ConfigError("the console needs viser: pip install 'flexopt[console]'") from None
        check_port(host, port)
        self.loop = loop = ConsoleLoop(problem, controller, overrides)
        self.server = viser.ViserServer(host=host, port=port, label=f"flexopt console: {problem.name}",
                                        verbose=False)
        if self.server.get_port() != port:  # taken between the check and viser's bind
            self.server.stop()
            raise ConfigError(f"--port {port}: {host}:{port} is in use; choose another port")
        self.url = f"http://{host}:{port}"
        # no share button: it would open a tunnel off the machine
        self.server.gui.configure_theme(control_width="large", show_share_button=False, show_logo=False)
        state = loop.state()
        self.scene = SceneView(self.server, problem, loop.sim.robot.radius, state, self._dragged)
        self.panel = Panel(self.server, loop, self.redraw, self.scene.set_target)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=loop.run_forever, args=(self._stop, self._stepped),
                                        name="flexopt-console-loop", daemon=True)
        self._drawn = self._read = -np.inf

    def _dragged(self, target: np.ndarray) -> None:
        self.loop.set_target(target)
        self.panel.show_target(target)

    def set_target(self, target: np.ndarray) -> None:
        """Move the tip target to ``target`` (3,) m, its handle and its typed field with it (a
        script's hand on the console)."""
        self._dragged(np.asarray(target, float))
        self.scene.set_target(self.loop.target)

    def _stepped(self) -> None:
        now = time.monotonic()
        if now - self._drawn >= 1.0 / FRAMES:
            self._drawn = now
            self.redraw(readouts=now - self._read >= 1.0 / READOUTS)

    def redraw(self, readouts: bool = True) -> None:
        """Draw the loop's state now (and its readouts)."""
        state = self.loop.state()
        self.scene.update(state)
        if readouts:
            self._read = time.monotonic()
            self.panel.update(state)

    def start(self) -> "Console":
        """Start the loop's thread (the server already serves)."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the loop and the server."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.server.stop()

    def __enter__(self) -> "Console":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()
