# A chain of modules for the retraction benchmark on robots of 2 to 8 modules (benchmarks/retraction.py).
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
