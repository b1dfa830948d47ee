# A thin 6-module arm: 22 mm modules, 7 mm radius, soft (E = 1 MPa), three chambers a module
# 4 mm from the axis that lengthen by up to 80 % at 150 kPa.
name: thin-arm-6
description: thin 6-module pneumatic arm, 22 mm modules, 7 mm radius
modules: 6
rest_length: 0.022
radius: 0.007
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
actuation:
  type: pneumatic
  chambers: 3
  offset: 0.004
  phase: 0.0
  strain: [0.0, 0.8]
  pressure: {max: 150000.0}
  youngs_modulus: 1000000.0
  density: 1100.0
