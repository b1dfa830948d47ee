"""Service-like requests to the node over two ``std_msgs/msg/String`` topics: JSON in, JSON out.

A request on ``/flexopt/request`` is ``{"id": ID, "op": OP, ...}``; the node answers each on
``/flexopt/reply`` with ``{"id": ID, "ok": true, ...}`` or ``{"id": ID, "ok": false, "reason": ...}``.
The operations:

- ``{"op": "forbid", "zone": ZONE}``: the zone (a mapping as in a problem file's ``forbidden``
  list: ``{"type": "sphere", "center": [x, y, z], "radius": r}``, m) holds from the next step on;
  ``{"op": "allow", "zone": ZONE}`` lifts it. The controller's zone log keeps when (step and s),
  and the node's checkpoint with it. The reply lists the zones in force.
- ``{"op": "hello"}``: the node's robot, controller, settings, dt (s), joint names and steps taken.
- ``{"op": "model"}``: the learned model (the mixture's priors, means (m) and covariances (m^2)).

From a shell with ROS 2: ``ros2 topic pub --once /flexopt/request std_msgs/msg/String
'{data: "{\\"id\\": 1, \\"op\\": \\"forbid\\", \\"zone\\": {\\"type\\": \\"sphere\\", \\"center\\": [0.02, 0, 0.12], \\"radius\\": 0.01}}"}'``.
"""
from __future__ import annotations

import json
from typing import Any, Mapping

import numpy as np

from .checks import Refused

OPS = ("forbid", "allow", "hello", "model")


def parse_request(text: str) -> dict[str, Any]:
    """The request in ``text``; Refused (one line) when it is not a JSON object with a known op."""
    try:
        request = json.loads(text)
    except ValueError as exc:
        raise Refused(f"/flexopt/request: not JSON ({exc})") from None
    if not isinstance(request, dict):
        raise Refused("/flexopt/request: a request is a JSON object {\"id\": ..., \"op\": ...}")
    if request.get("op") not in OPS:
        raise Refused(f"/flexopt/request: op {request.get('op')!r} is not one of {', '.join(OPS)}")
    if request["op"] in ("forbid", "allow") and not isinstance(request.get("zone"), dict):
        raise Refused(f"/flexopt/request: {request['op']} needs a zone mapping, e.g. "
                      "{\"type\": \"sphere\", \"center\": [0, 0, 0.1], \"radius\": 0.01}")
    return request


def request_id(text: str) -> Any:
    """The id of a request, even one refused (None when there is none to read)."""
    try:
        request = json.loads(text)
    except ValueError:
        return None
    return request.get("id") if isinstance(request, dict) else None


def reply_text(request_id: Any, ok: bool = True, **fields: Any) -> str:
    """The JSON reply to the request ``request_id``."""
    return json.dumps({"id": request_id, "ok": ok, **fields})


def pack(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Arrays as JSON (shape and values; floats read back to the same float64)."""
    return {k: {"shape": list(np.shape(v)), "data": np.asarray(v, float).ravel().tolist()} for k, v in arrays.items()}


def unpack(packed: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of :func:`pack`."""
    return {k: np.array(v["data"], float).reshape(v["shape"]) for k, v in packed.items()}
