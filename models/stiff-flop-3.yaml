# The 3-module STIFF-FLOP prototype used on the platform simulator (paper §6.3).
name: stiff-flop-3
description: STIFF-FLOP 3-module prototype (paper §6.3)
modules: 3
rest_length: 0.05
radius: 0.02
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
actuation:                # three pneumatic chambers a module (paper §5), SI units
  type: pneumatic
  chambers: 3               # evenly spaced, the first on the module's x axis
  offset: 0.01              # m, each chamber's axis from the module's axis (20 mm radius body)
  phase: 0.0                # rad
  strain: [0.0, 0.8]        # a chamber only lengthens: l_i in [L0, 1.8 L0], the module's max_elongation
  pressure: {max: 1.5e5}    # Pa, the largest gauge pressure of a chamber
  youngs_modulus: 1.0e6     # Pa, the body's stiffness: the rod plant's default (plant.youngs_modulus)
  density: 1100.0           # kg/m^3, the body's density: the rod plant's default (plant.density)
