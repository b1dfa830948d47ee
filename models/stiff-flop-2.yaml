# The STIFF-FLOP prototype of the paper (§3.2): 2 modules, 50 mm long, 40 mm diameter, +80 % elongation.
name: stiff-flop-2
description: STIFF-FLOP prototype, 2 pneumatic modules (paper §3.2)
modules: 2
rest_length: 0.05         # m, L0 of each module
radius: 0.02              # m, body radius (40 mm diameter)
max_elongation: 0.8       # L in [L0, 1.8 L0]
max_bending: 3.14         # rad, about 180 deg per module
nominal_elongation: 0.4   # desired length 1.4 L0, the middle of the range (paper §5)
insertion: [-0.3, 0.3]    # m, base position along the carrier axis
pivot: 0.6                # rad, largest tilt of the carrier axis about the trocar
actuation:                # three pneumatic chambers a module (paper §5), SI units
  type: pneumatic
  chambers: 3               # evenly spaced, the first on the module's x axis
  offset: 0.01              # m, each chamber's axis from the module's axis (20 mm radius body)
  phase: 0.0                # rad
  strain: [0.0, 0.8]        # a chamber only lengthens: l_i in [L0, 1.8 L0], the module's max_elongation
  pressure: {max: 1.5e5}    # Pa, the largest gauge pressure of a chamber
  youngs_modulus: 1.0e6     # Pa, the body's stiffness: the rod plant's default (plant.youngs_modulus)
  density: 1100.0           # kg/m^3, the body's density: the rod plant's default (plant.density)
