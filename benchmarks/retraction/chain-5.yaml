# A chain of modules for the retraction benchmark on robots of 2 to 8 modules (benchmarks/retraction.py).
name: chain-5
modules: 5
rest_length: 0.03
radius: 0.01
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.3, 0.3]
pivot: 0.6
description: 5 modules of 30 mm, 20 mm diameter
