# hall: a 15 x 15 x 5 m hall: 4-8 gates of 0.5-1.0 m, 2.5-7 m apart, 0.7-3 m up, split-S pairs,
# taking off from the floor.
arena: [15.0, 15.0, 5.0]
n_gates: [4, 8]
min_spacing: 2.5
max_spacing: 7.0
height_range: [0.7, 3.0]
max_turn: 2.2
max_climb: 0.45
gate_size: [0.5, 0.5]
gate_scale: [1.0, 2.0]
split_s_prob: 0.15
split_s_drop: 1.2
min_clearance: 1.5
start_distance: 2.0
start_height: 0.1
world_margin: 1.0
