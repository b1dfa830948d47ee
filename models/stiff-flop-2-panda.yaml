# The 2-module STIFF-FLOP prototype (paper §3.2) held by a Franka Panda through a rigid shaft, as
# on the lab's bench: the arm's base beside the patient, at the port's height, upside down in the
# trocar frame (z points into the patient; the panda's own z points up, out of it).
name: stiff-flop-2-panda
description: STIFF-FLOP prototype, 2 pneumatic modules, on a Franka Panda (example-robot-data URDF)
modules: 2
rest_length: 0.05
radius: 0.02
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
carrier:
  arm: panda
  flange: panda_link8       # the shaft runs along its z axis
  base: {position: [-0.45, 0.0, 0.0], rotation: [3.141592653589793, 0.0, 0.0]}   # m, rad (roll, pitch, yaw)
  shaft_length: 0.30        # m, flange to the base of module 1
  home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # rad, the panda's usual ready pose
