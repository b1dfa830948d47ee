name: corridor-2
description: >
  A narrow corridor (the corridor family of flexopt.sim.scenegen, by hand):
  the tip goes in, sideways over an organ straight ahead, then deep between that organ (inside
  the bend) and a second one closing its outside, 8 mm and 8 mm beyond the tip's radius
  from them. A body that cuts the corner meets the organ ahead.
robot: stiff-flop-2
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.0, 0.0, 0.104], semi_axes: [0.015, 0.05, 0.036]}
  - {type: ellipsoid, center: [0.101, 0.0, 0.07], semi_axes: [0.03, 0.045, 0.05]}
tip_path:
  - {to: [0.0, 0.0, 0.04], duration: 2.0}
  - {explore: {amplitude: 0.005, cycles: 2}, duration: 4.0}
  - {to: [0.043, 0.0, 0.04], duration: 4.0}
  - {to: [0.043, 0.0, 0.10], duration: 6.0}
controller: {}
