"""The node's status as ``diagnostic_msgs/msg/DiagnosticArray``: one DiagnosticStatus named
``flexopt/controller`` whose key/value pairs hold the step's result (flexopt.control.base.StepResult:
its status, residuals, slacks, time) and the node's counts of messages dropped or refused.

Numbers are written with Python's repr, which reads back to the same float64, so that a simulated
robot across the wire records what the controller did to the bit. Level: OK for an optimal step,
WARN for a fallback or a dropped message, ERROR when the node cannot command (no state, a
refused message).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from ..control.base import StepResult

NAME = "flexopt/controller"
OK, WARN, ERROR = 0, 1, 2
#: StepResult fields that travel (dq is the command itself; targets stay in the node).
_FIELDS = tuple(f.name for f in dataclasses.fields(StepResult) if f.name not in ("dq", "targets"))
_LISTS = ("active", "relaxed")


def _text(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (list, tuple)):
        return ",".join(value)
    return str(value)


def status_message(header: Mapping[str, Any], state: str, level: int, robot: str,
                   step: StepResult | None = None, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The DiagnosticArray (dict) of the node: ``state`` (e.g. "running", "waiting_for_state")
    as its message, the step's fields and ``extra`` (counts, the step number, dt) as key/values."""
    values = {"state": state}
    if step is not None:
        values.update({name: getattr(step, name) for name in _FIELDS})
    values.update(extra or {})
    return {"header": dict(header), "status": [{
        "level": level, "name": NAME, "message": state if step is None else f"{state}: {step.status}",
        "hardware_id": robot, "values": [{"key": k, "value": _text(v)} for k, v in values.items()]}]}


def values_of(msg: Any) -> dict[str, str]:
    """The key/values of the node's DiagnosticStatus in a DiagnosticArray sample ({} if absent)."""
    for status in msg.status:
        if status.name == NAME:
            return {kv.key: kv.value for kv in status.values}
    return {}


def step_result(values: Mapping[str, str], dq: np.ndarray) -> StepResult:
    """The StepResult a status's values describe, with the command's ``dq``."""
    kinds = {f.name: f.type for f in dataclasses.fields(StepResult)}
    out: dict[str, Any] = {}
    for name in _FIELDS:
        text = values[name]
        if name in _LISTS:
            out[name] = [x for x in text.split(",") if x]
        elif kinds[name] in ("bool", bool):
            out[name] = text == "true"
        elif kinds[name] in ("float", float):
            out[name] = float(text)
        else:
            out[name] = text
    return StepResult(dq=dq, **out)
