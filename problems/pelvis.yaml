name: pelvis
description: >
  Total mesorectal excision (paper §3.1): a 4-module arm at surgical size enters the abdomen,
  then goes down a narrow, roughly cylindrical channel offset from the trocar axis and bounded by
  bone-like ellipsoids (pubic bones on each side, sacrum and bladder front and back), and cuts
  at its bottom.
robot: surgical-4
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.008, 0.0, 0.14], semi_axes: [0.012, 0.035, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [0.072, 0.0, 0.14], semi_axes: [0.012, 0.035, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [0.04, 0.032, 0.145], semi_axes: [0.03, 0.012, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [0.04, -0.032, 0.145], semi_axes: [0.03, 0.012, 0.05], rotation: [0.0, 0.0, 0.0]}
tip_path:
  - {to: [0.0, 0.0, 0.03], duration: 2.0}
  - {explore: {amplitude: 0.01, cycles: 2}, duration: 5.0}
  - {to: [0.04, 0.0, 0.17], via: [[0.04, 0.0, 0.075]], duration: 10.0}
  - {cut: {direction: [0, 1, 0], amplitude: 0.008, cycles: 3}, duration: 6.0}
controller: {}
