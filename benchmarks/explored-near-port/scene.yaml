# A 4-module robot exploring 12 mm around a point 5 cm inside the port. With the explored-space rule
# on (--set explored_rule=true), the rule's slack would bend the modules outside the patient and slide
# the body through the port; the bound on the port point's slide along the body (the setting
# trocar_slip) holds it (tests/test_explored.py runs its first three segments). qp by default is clean.
name: explored-near-port
robot: robot.yaml
dt: 0.01
obstacles:
  - {type: sphere, center: [0.035, 0.0, 0.09], radius: 0.015}
  - {type: ellipsoid, center: [-0.03, 0.01, 0.13], semi_axes: [0.015, 0.02, 0.02], rotation: [0.0, 0.3, 0.0]}
tip_path:
  - {to: [0.0, 0.0, 0.05], duration: 3.0}
  - {explore: {amplitude: 0.012, cycles: 2}, duration: 5.0}
  - {to: [0.005, 0.0, 0.14], via: [[0.0, 0.0, 0.1]], duration: 6.0}
  - {random: {count: 3, radius: 0.008, seed: 4}, duration: 6.0}
  - {retract: {speed: 0.02}}
controller: {}
forbidden:
  - {type: sphere, center: [0.02, 0.0, 0.12], radius: 0.004, from: 10.0}
