"""Body controllers behind one interface, by name: ``qp`` (default, :mod:`.qp_controller`),
``pinv``, ``closest``, ``ik`` (:mod:`.baselines`) and ``oracle`` (:mod:`.oracle`), on the base of
:mod:`.base`.

A controller knows the robot, its configuration and the tip commands it received; never the
organs (paper §1): what it knows of free space it learned from the tip (Controller.observe, after
every step). Units: q in rad and m, tip velocity in m/s, dt in s, dq per step in q's units.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import ConfigError
from ..robot import Robot, RobotSpec
from .base import Controller, StepResult
from .baselines import ClosestController, IKController, PinvController
from .oracle import OracleController
from .protocol import Limit, Task
from .qp_controller import QPController
from .settings import ControllerSettings
from .state import ControllerState

__all__ = ["CONTROLLERS", "ClosestController", "Controller", "IKController", "OracleController", "PinvController",
           "QPController", "StepResult", "controller_from_state", "make_controller"]


CONTROLLERS: dict[str, type[Controller]] = {
    "qp": QPController, "pinv": PinvController, "closest": ClosestController, "ik": IKController,
    "oracle": OracleController}


def make_controller(name: str, robot: Robot, settings: ControllerSettings | dict[str, Any] | None = None,
                    tasks: Sequence[Task | Any] = (), limits: Sequence[Limit | Any] = (), *,
                    organs: Sequence[Any] = (), **overrides: Any) -> Controller:
    """A controller by name ("qp" default, "pinv", "closest", "ik"; "oracle", which must be given
    the scene's ``organs`` as zones) for ``robot``.

    ``settings`` is a :class:`ControllerSettings` or a mapping of overrides; keyword arguments
    override single fields (validated: unknown names and bad values raise ConfigError).
    ``tasks``, ``limits``: a user's own tasks and limits for ``qp`` (QPController.add_task,
    QPController.add_limit; the protocol of flexopt.control.protocol, or its older forms).
    """
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    if isinstance(settings, ControllerSettings):
        settings = settings.replace(**overrides) if overrides else settings
    else:
        merged = dict(settings or {})
        merged.update(overrides)
        settings = ControllerSettings.from_dict(merged)
    if name == "oracle":
        return OracleController(robot, settings, tuple(organs))
    if organs:
        raise ConfigError(f"controller {name!r} is not given the organs (only the oracle knows them)")
    if tasks or limits:
        if name != "qp":
            raise ConfigError(f"controller {name!r} takes no {'tasks' if tasks else 'limits'} (only qp stacks them)")
        return QPController(robot, settings, limits, tasks)
    return CONTROLLERS[name](robot, settings)


def controller_from_state(state: ControllerState, robot: Robot | None = None) -> Controller:
    """A controller rebuilt from ``state`` (its name and settings), continuing exactly where the
    saved one was; ``robot`` defaults to one built from the robot fields of the state. A user's
    own tasks and limits are not part of the state: add them again (``add_task``, ``add_limit``)
    before the next step, for the commands to be those the saved controller would give."""
    robot = robot or Robot(RobotSpec.from_dict(state.robot, source="controller state: robot"))
    ctrl = make_controller(state.controller, robot, state.settings)
    ctrl.restore(state)
    return ctrl
