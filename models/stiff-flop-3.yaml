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
