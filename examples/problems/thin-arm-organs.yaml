name: thin-arm-organs
description: >
  The thin 6-module arm on the Cosserat rod with 1 g sideways (out of the plane it bends in):
  it enters, explores in front of the trocar, then reaches sideways past two organs.
robot: ../models/thin-arm-6.yaml
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [-0.02, 0.0, 0.14], semi_axes: [0.03, 0.05, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [0.10, 0.0, 0.13], semi_axes: [0.025, 0.05, 0.06], rotation: [0.0, 0.0, 0.0]}
tip_path:
  - {to: [0.0, 0.0, 0.05], duration: 3.0}
  - {explore: {amplitude: 0.015, cycles: 2}, duration: 6.0}
  - {to: [0.045, 0.0, 0.17], via: [[0.045, 0.0, 0.07]], duration: 8.0}
plant: {type: elastica, youngs_modulus: 1000000.0, density: 1100.0, gravity: [0.0, 9.81, 0.0]}
controller: {bending_rate: 2.0}
