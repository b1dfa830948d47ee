"""ROS 2 message definitions and CDR through rosbags' type store of ROS 2 Humble.

rosbags (pure Python) carries the released distributions' message definitions, so flexopt holds
none of its own: :func:`msgdef` gives a type's full ``ros2msg`` text with its dependencies (what
an MCAP schema holds), :func:`to_rosbags` turns the dict content of :mod:`flexopt.ros.markers`
into rosbags' message objects, which :func:`cdr` serializes (little-endian CDR with its 4-byte
encapsulation header, as ROS 2 puts it on the wire and in a rosbag2).
"""
from __future__ import annotations

from functools import lru_cache, partial
from typing import Any, Callable, Mapping

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from ..errors import ConfigError

#: The ROS 2 distribution whose message definitions are written (rosbags' name).
STORE = Stores.ROS2_HUMBLE
#: numpy dtypes of ROS 2's primitive types in a sequence or array (rosbags takes numpy arrays).
_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
          "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


@lru_cache(maxsize=1)
def typestore():
    """rosbags' type store of :data:`STORE`."""
    return get_typestore(STORE)


def msgdef(typename: str) -> str:
    """The ``ros2msg`` definition of ``typename`` (e.g. ``sensor_msgs/msg/JointState``) followed
    by those of the types it uses, each after a line of "=" and ``MSG: package/Name``."""
    return typestore().generate_msgdef(_known(typename), ros_version=2)[0]


def to_rosbags(typename: str, content: Mapping[str, Any] | None) -> Any:
    """The rosbags message object of ``typename`` with the fields of the dict ``content``
    (missing fields: ROS 2's defaults)."""
    return _converter(_known(typename))(content)


def cdr(typename: str, content: Mapping[str, Any] | None) -> bytes:
    """The message ``content`` of ``typename`` serialized as CDR (bytes)."""
    return bytes(typestore().serialize_cdr(to_rosbags(typename, content), typename))


def _known(typename: str) -> str:
    if typename not in typestore().fielddefs:
        raise ConfigError(f"{typename}: not a message type of {STORE.value}")
    return typename


@lru_cache(maxsize=None)
def _converter(typename: str) -> Callable[[Mapping[str, Any] | None], Any]:
    """dict -> rosbags object of ``typename``, its fields' converters looked up once."""
    store = typestore()
    cls, fields = store.types[typename], [(name, _field(kind)) for name, kind in store.fielddefs[typename][1]]

    def convert(content: Mapping[str, Any] | None) -> Any:
        content = content or {}
        return cls(**{name: field(content.get(name)) for name, field in fields})
    return convert


def _field(kind: tuple) -> Callable[[Any], Any]:
    """The converter of one field of rosbags' field definition ``kind``."""
    node, detail = kind
    if node == Nodetype.NAME:  # a nested message
        return lambda value: _converter(detail)(value)
    if node == Nodetype.BASE:
        return partial(_primitive, detail[0])
    (inner_node, inner), length = detail  # an array (fixed length) or a sequence
    item = _field((inner_node, inner))
    numeric = inner_node == Nodetype.BASE and inner[0] in _NUMPY

    def convert(value: Any) -> Any:
        values = list(value if value is not None else [])
        if node == Nodetype.ARRAY and len(values) < length:
            values += [None] * (length - len(values))
        if numeric:
            return np.array([item(v) for v in values], dtype=_NUMPY[inner[0]])
        return [item(v) for v in values]
    return convert


def _primitive(name: str, value: Any) -> Any:
    if name == "string":
        return "" if value is None else str(value)
    if name == "bool":
        return bool(value)
    if name.startswith("float"):
        return 0.0 if value is None else float(value)
    return 0 if value is None else int(value)
