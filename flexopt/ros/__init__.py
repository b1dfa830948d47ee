"""ROS 2 messages of flexopt's robot and scene, and recordings of runs (MCAP, rosbag2).

:mod:`flexopt.ros.markers` builds the messages' content as plain dicts; :mod:`flexopt.ros.serialize`
holds the ROS 2 definitions and CDR (through rosbags); :mod:`flexopt.ros.recording` writes a saved
run as MCAP and rosbag2 (``flexopt export RUN_DIR --mcap FILE --rosbag2 DIR``).
"""
