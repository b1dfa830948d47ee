# Three tendon-driven modules: three tendons a module, 6 mm from the axis of a 16 mm body. A tendon
# only pulls; the backbone is a spring that the tensions compress a little.
#
# How the ranges map: rest_length is the backbone fully compressed, at the largest tension; with
# no tension it springs back to (1 + max_elongation) L0 = 1.02 L0 (the model's L in [L0, 1.02 L0]:
# nearly fixed). A tendon's path lies along the bent backbone, l_i = L - d theta cos(phi - phi_i)
# (flexopt.robot.actuation): the inside tendon is pulled in, the outside ones paid out. Its strain
# range [lo, hi] (of L0) is how far the drive pulls it in and pays it out: lo = -0.25 pulls it in
# by 10 mm, hi = 0.27 pays it out by the backbone's 2 % plus 10 mm. The bend then reaches
# min(L - (1 + lo) L0, (1 + hi) L0 - L) / d in every direction: 1.67 rad at either end of the
# backbone's range, 1.73 rad at mid range (flexopt robot tendon-3 prints it); max_bending's box
# is wider and never binds.
name: tendon-3
description: 3 tendon-driven modules (16 mm diameter, 40 mm modules, 3 tendons each)
modules: 3
rest_length: 0.04         # m, the backbone at the largest tension
radius: 0.008             # m
max_elongation: 0.02      # the backbone's spring-back: L in [L0, 1.02 L0]
max_bending: 2.2          # rad, the box of each bending component (the tendons bound the bend)
nominal_elongation: 0.01  # the middle of the backbone's range
insertion: [-0.2, 0.2]    # m
pivot: 0.5                # rad
actuation:
  type: tendon
  chambers: 3               # tendons, evenly spaced
  offset: 0.006             # m
  phase: 0.0                # rad
  strain: [-0.25, 0.27]     # l_i in [0.75 L0, 1.27 L0]
  tension: {max: 20.0}      # N, the largest pull of a tendon (tensions >= 0: a tendon only pulls)
  youngs_modulus: 1.0e6     # Pa
  density: 1100.0           # kg/m^3
