name: random-motion
description: >
  Paper §6.1, second experiment: after the insertion of the insertion scene, a series of random
  tip motions that keep clear of the organs (seeded); the body must keep out of them unaided.
robot: stiff-flop-2
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [-0.02, 0.0, 0.14], semi_axes: [0.03, 0.05, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [0.10, 0.0, 0.13], semi_axes: [0.025, 0.05, 0.06], rotation: [0.0, 0.0, 0.0]}
tip_path:
  - {to: [0.0, 0.0, 0.05], duration: 3.0}
  - {explore: {amplitude: 0.015, cycles: 2}, duration: 6.0}
  - {to: [0.045, 0.0, 0.17], via: [[0.045, 0.0, 0.07]], duration: 8.0}
  - {random: {count: 5, radius: 0.015, seed: 1}, duration: 10.0}
controller: {}
