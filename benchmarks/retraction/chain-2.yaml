# Written from the README's model format alone (issue 14: retraction on robots of 2-8 modules).
name: chain-2
modules: 2
rest_length: 0.04
radius: 0.012
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
description: 2 modules of 40 mm, 24 mm diameter
