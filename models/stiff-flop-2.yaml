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
