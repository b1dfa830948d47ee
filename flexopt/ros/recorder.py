"""``--record FILE.mcap``: every sample a node or simulated robot sent or received, as it went.

Each topic is an MCAP channel (ROS 2 topic name, message encoding ``cdr``) with the ``ros2msg``
schema of its type (flexopt.ros.serialize.msgdef: rosbags' ROS 2 definitions), and each message
the CDR bytes of the sample as they were on the wire, logged at the wall time (ns since the
epoch) it was written or taken (the header stamps inside are the robot's clock). Foxglove, ``ros2 bag`` (rosbag2's MCAP storage) and mcap-ros2-support read it.
"""
from __future__ import annotations

from pathlib import Path
from typing import BinaryIO

from ..errors import ConfigError


class McapRecorder:
    """An open MCAP file; call it as the bus's record hook, :meth:`close` at the end."""

    def __init__(self, path: str | Path):
        from mcap.writer import Writer

        self.path = Path(path)
        try:
            self._file: BinaryIO = open(self.path, "wb")
        except OSError as exc:
            raise ConfigError(f"--record {path}: cannot be written ({exc.strerror or exc})") from None
        self._writer = Writer(self._file)
        self._writer.start(profile="ros2", library="flexopt")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.messages = 0

    def __call__(self, topic: str, type_name: str, data: bytes, log_time: int) -> None:
        from .serialize import msgdef

        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(type_name, "ros2msg", msgdef(type_name).encode())
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, "cdr", self._schemas[type_name])
        self._writer.add_message(self._channels[topic], log_time, data, log_time, self.messages)
        self.messages += 1

    def close(self) -> None:
        """Write the file's index and summary and close it."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()

