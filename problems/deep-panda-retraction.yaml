name: deep-panda-retraction
description: >
  deep-panda, then the automatic retraction from that deep with the Panda holding the shaft: the
  remote centre of motion while the shaft is in the port, then the body straightened module by
  module before each reaches it, the trocar held.
robot: stiff-flop-2-panda
dt: 0.01
obstacles:
  - {type: ellipsoid, center: [0.06, 0.0, 0.15], semi_axes: [0.03, 0.05, 0.05], rotation: [0.0, 0.0, 0.0]}
  - {type: ellipsoid, center: [-0.06, 0.02, 0.22], semi_axes: [0.03, 0.04, 0.04], rotation: [0.0, 0.0, 0.3]}
tip_path:
  - {to: [0.0, 0.0, 0.05], duration: 3.0}
  - {explore: {amplitude: 0.012, cycles: 2}, duration: 5.0}
  - {to: [0.0, -0.02, 0.23], via: [[0.0, 0.0, 0.12]], duration: 8.0}
  - {cut: {direction: [1.0, 0.0, 0.0], amplitude: 0.01, cycles: 2}, duration: 6.0}
  - {retract: {speed: 0.02}}
controller: {}
