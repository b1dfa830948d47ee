name: corridor-3
description: >
  A narrow corridor (the corridor family of flexopt.sim.scenegen, by hand):
  the tip goes in, sideways over an organ straight ahead, then deep between that organ (inside
  the bend) and a second one closing its outside, 7 mm and 9 mm beyond the tip's radius
  from them. A body that cuts the corner meets the organ ahead.
robot: stiff-flop-3
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.0, 0.0, 0.1335], semi_axes: [0.012, 0.045, 0.0465]}
  - {type: ellipsoid, center: [0.093, 0.0, 0.10], semi_axes: [0.025, 0.048, 0.06]}
tip_path:
  - {to: [0.0, 0.0, 0.06], duration: 2.0}
  - {explore: {amplitude: 0.005, cycles: 2}, duration: 4.0}
  - {to: [0.039, 0.0, 0.06], duration: 4.0}
  - {to: [0.039, 0.0, 0.14], duration: 6.0}
controller: {}
