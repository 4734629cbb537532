# studio: a 10 x 6 x 3.5 m studio: 3-8 gates of 0.4-0.8 m, 1.5-4 m apart, 0.55-2.3 m up, a few
# split-S pairs, taking off from the floor.
arena: [10.0, 6.0, 3.5]
n_gates: [3, 8]
min_spacing: 1.5
max_spacing: 4.0
height_range: [0.55, 2.3]
max_turn: 2.4
max_climb: 0.5
gate_size: [0.4, 0.4]
gate_scale: [1.0, 2.0]
split_s_prob: 0.1
split_s_drop: 1.0
min_clearance: 1.0
start_distance: 1.2
start_height: 0.1
world_margin: 0.6
