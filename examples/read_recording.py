"""Read an MCAP recording of a run (``flexopt export RUN_DIR --mcap FILE``) back with mcap and
mcap-ros2-support alone (they decode by the file's own ros2msg schemas, not by flexopt) and check
it against the run: messages per topic, and the largest difference between the joint states'
positions and the trajectory's q, and between their stamps and its time.

    python examples/read_recording.py RUN_DIR FILE.mcap
"""
from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

run_dir, recording = Path(sys.argv[1]), Path(sys.argv[2])
with np.load(run_dir / "trajectory.npz") as data:
    q, t = data["q"], data["t"]

topics: Counter = Counter()
positions, stamps = [], []
with open(recording, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        topics[f"{channel.topic} ({schema.name})"] += 1
        if channel.topic == "/flexopt/joint_states":
            positions.append(decoded.position)
            stamps.append(decoded.header.stamp.sec + 1e-9 * decoded.header.stamp.nanosec)

for topic, count in sorted(topics.items()):
    print(f"{count:6d}  {topic}")
print(f"steps in the run: {len(t)}; joint states: {len(positions)}")
print(f"max |position - q|: {np.max(np.abs(np.array(positions) - q)):.3g}")
print(f"max |stamp - t|: {np.max(np.abs(np.array(stamps) - t)):.3g} s")
