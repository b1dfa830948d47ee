"""The console's GUI panel in viser: play, pause and reset, the controller, the tip target in
mm (the handle's twin, for a person who prefers to type), and the live readouts: time, status,
clearance, and each module's length and bend against its limits."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..errors import FlexoptError
from .loop import ConsoleLoop, ConsoleState

MM = 1e3
LEGEND = """pink: organs · blue: the body's tube · black dot: its tip · red dot: the reference the
controller is given · white dot with arrows: the tip target (drag it) · green wire: the explored
space (the learned mixture, 1 sigma) · amber: forbidden zones · dark ring: the trocar port"""


def readouts(state: ConsoleState, error: str = "") -> str:
    """The readouts as Markdown: time, step, controller, status, clearance (mm) and a table of
    the modules' lengths (mm) and bending angles (deg) with their limits, and on a model with
    chambers or tendons their shortest and longest (mm) with their range."""
    # on a model with chambers (tendons), their lengths against their range: the bend's limit there
    actuated = bool(state.modules) and state.modules[0].actuators is not None
    chambers = (" actuators (mm) | range (mm) |", "---|---|") if actuated else ("", "")
    clearance = "body outside" if not np.isfinite(state.clearance) else f"{state.clearance * MM:.1f} mm"
    lines = [f"**t** {state.t:.2f} s · **step** {state.steps} · {'playing' if state.playing else 'paused'}",
             "",
             f"**status** {state.status} · **clearance** {clearance}",
             "",
             f"**tip** {' '.join(f'{x * MM:.1f}' for x in state.tip)} mm",
             "",
             "| module | length (mm) | range (mm) | bend (deg) | max (deg) |" + chambers[0],
             "|---|---|---|---|---|" + chambers[1]]
    for i, m in enumerate(state.modules, 1):
        row = (f"| {i} | {m.length * MM:.1f} | {m.min_length * MM:.1f}-{m.max_length * MM:.1f} | "
               f"{np.degrees(m.bending):.1f} | {np.degrees(m.max_bending):.0f} |")
        if m.actuators is not None:
            row += (f" {m.actuators[0] * MM:.1f}-{m.actuators[1] * MM:.1f} | "
                    f"{m.actuator_range[0] * MM:.1f}-{m.actuator_range[1] * MM:.1f} |")
        lines.append(row)
    if error:
        lines += ["", f"**error:** {error}"]
    return "\n".join(lines)


class Panel:
    """The GUI of one console: buttons and selector call the loop; ``redraw()`` is called after
    an action that changes the state while the loop is paused; ``set_target(m)`` moves the
    scene's handle."""

    def __init__(self, server: Any, loop: ConsoleLoop, redraw: Callable[[], None],
                 set_target: Callable[[np.ndarray], None]):
        gui, self.loop = server.gui, loop
        self._redraw, self._move_handle = redraw, set_target
        self._syncing = False
        with gui.add_folder("Run"):
            play, pause, reset = gui.add_button("Play", icon="player-play"), \
                gui.add_button("Pause", icon="player-pause"), gui.add_button("Reset", icon="refresh")
            self.controller = gui.add_dropdown("Controller", loop.controllers, initial_value=loop.sim.controller_name,
                                               hint="picking one runs it from the rest pose")
            self.target = gui.add_vector3("Tip target (mm)", tuple(loop.target * MM), step=0.5,
                                          hint="the handle's position; drag the handle or type")
        with gui.add_folder("Zones"):
            self.radius = gui.add_number("Zone radius (mm)", 10.0, min=1.0, max=50.0, step=1.0)
            forbid, lift = gui.add_button("Forbid a sphere at the target", icon="ban"), gui.add_button("Lift the zones")
        with gui.add_folder("Readouts"):
            self.text = gui.add_markdown(readouts(loop.state()))
        with gui.add_folder("Colours", expand_by_default=False):
            gui.add_markdown(LEGEND)

        play.on_click(lambda _: loop.play())
        pause.on_click(lambda _: self._then_redraw(loop.pause))
        reset.on_click(lambda _: self._then_redraw(self._reset))
        self.controller.on_update(lambda _: self._then_redraw(lambda: loop.set_controller(self.controller.value)))
        self.target.on_update(lambda _: self._typed_target())
        forbid.on_click(lambda _: self._then_redraw(lambda: loop.forbid_at_target(self.radius.value / MM)))
        lift.on_click(lambda _: self._then_redraw(loop.lift_zones))

    def _then_redraw(self, action: Callable[[], Any]) -> None:
        """Do ``action`` and draw its result; a FlexoptError it raises is shown, not raised."""
        self.loop.error = ""
        try:
            action()
        except FlexoptError as exc:
            self.loop.error = str(exc)
        self._redraw()

    def _reset(self) -> None:
        self.loop.reset()
        self.show_target(self.loop.target)
        self._move_handle(self.loop.target)

    def _typed_target(self) -> None:
        if self._syncing:
            return
        target = np.asarray(self.target.value, float) / MM
        self.loop.set_target(target)
        self._move_handle(target)

    def show_target(self, target: np.ndarray) -> None:
        """Show the target ``target`` (m), moved by the handle, in the typed field."""
        self._syncing = True
        try:
            self.target.value = tuple(float(x) for x in np.round(np.asarray(target) * MM, 2))
        finally:
            self._syncing = False

    def update(self, state: ConsoleState) -> None:
        """Show ``state``'s readouts."""
        self.text.content = readouts(state, self.loop.error)
