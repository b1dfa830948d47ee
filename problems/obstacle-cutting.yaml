name: obstacle-cutting
description: >
  Paper §6.3: a 3-module robot, an organ straight ahead of the trocar. The surgeon shows the space
  beside it, inserts the tip around it, brings it back toward the central line behind it and cuts
  back and forth there; the body must keep its curved shape around the organ.
robot: stiff-flop-3
dt: 0.01
obstacles:
  - {type: sphere, center: [0.0, 0.0, 0.12], radius: 0.025}
tip_path:
  - {to: [0.0, 0.0, 0.04], duration: 2.0}
  - {explore: {amplitude: 0.015, cycles: 2}, duration: 5.0}
  - {to: [0.0, 0.0, 0.23], via: [[0.055, 0.0, 0.08], [0.06, 0.0, 0.17]], duration: 12.0}
  - {cut: {direction: [1, 0, 0], amplitude: 0.012, cycles: 3}, duration: 6.0}
controller: {}
