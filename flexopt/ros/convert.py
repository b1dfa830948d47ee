"""ROS 2 messages from plain dicts (flexopt.ros.markers' form) to DDS samples (flexopt.ros.messages).

A dict holds a message's fields by their ROS 2 names; a field left out takes its ROS 2 default
(0, "", False, an empty sequence, a nested message of defaults), so that the same dict fills a
DDS sample, an MCAP message and a rosbags message alike.
"""
from __future__ import annotations

import typing
from functools import lru_cache
from typing import Any, Mapping

from cyclonedds.idl import IdlStruct

Message = dict[str, Any]


@lru_cache(maxsize=None)
def _fields(cls: type) -> tuple[tuple[str, str, Any], ...]:
    """(name, kind, what) of each field of an IDL struct: kind "struct" (what: its class),
    "sequence" (what: the element's class or Python type) or "scalar" (what: the Python type)."""
    out = []
    for name, hint in typing.get_type_hints(cls, include_extras=True).items():
        if isinstance(hint, type) and issubclass(hint, IdlStruct):
            out.append((name, "struct", hint))
        elif typing.get_origin(hint) is typing.Annotated:
            base = typing.get_args(hint)[0]
            if typing.get_origin(base) is not None:  # Sequence[X]
                out.append((name, "sequence", typing.get_args(base)[0]))
            else:
                out.append((name, "scalar", base))
        else:
            out.append((name, "scalar", hint))
    return tuple(out)


def _value(kind: str, what: Any, value: Any) -> Any:
    if kind == "struct":
        return build(what, value)
    if kind == "sequence":
        items = [] if value is None else value
        if isinstance(what, type) and issubclass(what, IdlStruct):
            return [build(what, item) for item in items]
        return [what(item) for item in items]
    return what() if value is None else what(value)


def build(cls: type, data: Mapping[str, Any] | None = None) -> Any:
    """The ``cls`` sample (an IDL struct of flexopt.ros.messages) of the dict ``data``; fields
    left out take their ROS 2 defaults; a TypeError names keys that are no field of it."""
    data = dict(data or {})
    fields = _fields(cls)
    unknown = set(data) - {name for name, _, _ in fields}
    if unknown:
        raise TypeError(f"{cls.__name__}: no field {', '.join(sorted(unknown))}")
    return cls(**{name: _value(kind, what, data.get(name)) for name, kind, what in fields})

