# A chain of modules for the retraction benchmark on robots of 2 to 8 modules (benchmarks/retraction.py).
name: chain-8
modules: 8
rest_length: 0.02
radius: 0.006
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
description: 8 modules of 20 mm, 12 mm diameter
