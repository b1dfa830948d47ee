"""ROS 2 messages of flexopt's robot and scene, recordings of runs (MCAP, rosbag2), and the
controller in a robot's loop over DDS.

:mod:`flexopt.ros.markers` builds the messages' content as plain dicts; :mod:`flexopt.ros.serialize`
holds the ROS 2 definitions and CDR (through rosbags); :mod:`flexopt.ros.recording` writes a saved
run as MCAP and rosbag2 (``flexopt export RUN_DIR --mcap FILE --rosbag2 DIR``).

Over DDS (Cyclone DDS, with ROS 2's names and wire format, so a ROS 2 system on rmw_cyclonedds
sees its own): :mod:`~flexopt.ros.messages` (the types as IDL structs), :mod:`~flexopt.ros.convert`
(dicts to samples), :mod:`~flexopt.ros.topics`, :mod:`~flexopt.ros.bus` (the participant, the
loopback configuration), :mod:`~flexopt.ros.checks` (the fail-safe's guards),
:mod:`~flexopt.ros.status`, :mod:`~flexopt.ros.requests` (zones at run time),
:mod:`~flexopt.ros.node` with :mod:`~flexopt.ros.node_checkpoint` (``flexopt node``),
:mod:`~flexopt.ros.remote` and :mod:`~flexopt.ros.robot_sim` (``flexopt robot-sim``), and
:mod:`~flexopt.ros.recorder` (``--record FILE.mcap``).
"""
