name: corridor-4
description: >
  A narrow corridor (the corridor family of flexopt.sim.scenegen, by hand):
  the tip goes in, sideways over an organ straight ahead, then deep between that organ (inside
  the bend) and a second one closing its outside, 6 mm and 7 mm beyond the tip's radius
  from them. A body that cuts the corner meets the organ ahead.
robot: surgical-4
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.0, 0.0, 0.0695], semi_axes: [0.004, 0.015, 0.0225]}
  - {type: ellipsoid, center: [0.037, 0.0, 0.0575], semi_axes: [0.008, 0.016, 0.0285]}
tip_path:
  - {to: [0.0, 0.0, 0.035], duration: 2.0}
  - {explore: {amplitude: 0.0015, cycles: 2}, duration: 4.0}
  - {to: [0.016, 0.0, 0.035], duration: 4.0}
  - {to: [0.016, 0.0, 0.08], duration: 6.0}
controller: {}
