name: near-port-4
modules: 4
rest_length: 0.03
radius: 0.009
max_elongation: 0.7
max_bending: 2.5
nominal_elongation: 0.35
insertion: [-0.25, 0.25]
pivot: 0.5
