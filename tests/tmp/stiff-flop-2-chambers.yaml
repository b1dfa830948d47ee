# stiff-flop-2 with its three chambers (paper §5): 10 mm from the axis, lengthening by up to 80 %.
name: stiff-flop-2-chambers
description: STIFF-FLOP prototype, 2 pneumatic modules with three chambers each
modules: 2
rest_length: 0.05
radius: 0.02
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
actuation:
  type: pneumatic
  chambers: 3
  offset: 0.01
  phase: 0.0
  strain: [0.0, 0.8]
  pressure: {max: 150000.0}
