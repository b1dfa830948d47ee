name: hook-3
description: >
  A stretch-and-hook scene (the hook family of flexopt.sim.scenegen, seed 9 for stiff-flop-3):
  the tip goes in along the axis past an organ beside it, then hooks around the organ's far
  end and back (a 168 degree hook). A body that cuts the hook's corner
  meets the organ.
robot: stiff-flop-3
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.0426, -0.025, 0.1042], semi_axes: [0.019, 0.0558, 0.0217], rotation: [0.0, 0.0, 5.7515]}
tip_path:
  - {to: [0.0, 0.0, 0.0558], duration: 2}
  - {explore: {amplitude: 0.005, cycles: 2}, duration: 4}
  - {to: [0.0, 0.0, 0.1042], duration: 3}
  - {to: [0.0843, -0.0496, 0.1142], via: [[0.0013, -0.0007, 0.1162], [0.005, -0.0029, 0.1275], [0.011, -0.0065, 0.1373], [0.0188, -0.0111, 0.1452], [0.0281, -0.0165, 0.1507], [0.0382, -0.0225, 0.1534], [0.0486, -0.0286, 0.1531], [0.0587, -0.0345, 0.15], [0.0677, -0.0398, 0.1441], [0.0753, -0.0443, 0.1358], [0.0809, -0.0476, 0.1257]], duration: 10}
controller: {}
