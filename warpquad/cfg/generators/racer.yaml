# racer: a 5-inch racer in open air at split_s.yaml scale, 1.5 m gates 6-13 m apart, split-S pairs.
n_gates: [6, 10]
min_spacing: 6.0
max_spacing: 13.0
height_range: [1.0, 4.0]
max_turn: 1.75
max_climb: 0.4
gate_size: [1.5, 1.5]
split_s_prob: 0.25
split_s_drop: 2.0
min_clearance: 3.0
start_distance: 4.0
world_margin: 3.0
floor: 0.05
