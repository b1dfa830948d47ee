# Four modules scaled to surgical size: 12 mm diameter (fits a 12 mm trocar), 20 mm rest length.
name: surgical-4
description: 4-module arm at surgical scale (12 mm diameter, 20 mm modules)
modules: 4
rest_length: 0.02
radius: 0.006
max_elongation: 0.8
max_bending: 3.14
nominal_elongation: 0.4
insertion: [-0.2, 0.25]
pivot: 0.5
