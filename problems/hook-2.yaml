name: hook-2
description: >
  A stretch-and-hook scene (the hook family of flexopt.sim.scenegen, seed 0 for stiff-flop-2):
  the tip goes in along the axis past an organ beside it, then hooks around the organ's far
  end and back (a 147 degree hook). A body that cuts the hook's corner
  meets the organ.
robot: stiff-flop-2
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.0326, -0.0199, 0.0702], semi_axes: [0.0106, 0.0482, 0.0102], rotation: [0.0, 0.0, 5.735]}
tip_path:
  - {to: [0.0, 0.0, 0.0371], duration: 2}
  - {explore: {amplitude: 0.005, cycles: 2}, duration: 4}
  - {to: [0.0, 0.0, 0.0702], duration: 3}
  - {to: [0.0601, -0.0367, 0.0909], via: [[0.0011, -0.0007, 0.08], [0.0042, -0.0026, 0.0891], [0.0092, -0.0056, 0.0969], [0.0158, -0.0096, 0.103], [0.0235, -0.0143, 0.1069], [0.0317, -0.0194, 0.1085], [0.04, -0.0245, 0.1075], [0.0479, -0.0292, 0.104], [0.0547, -0.0334, 0.0984]], duration: 7}
controller: {}
