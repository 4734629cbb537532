# course40: a 40 x 40 x 8 m course: 5-10 gates of 1.0-1.5 m, 5-15 m apart, from 0.9 m (the largest
# gate's frame just off the floor) to 4 m up, climbs and dives, split-S pairs.
arena: [40.0, 40.0, 8.0]
n_gates: [5, 10]
min_spacing: 5.0
max_spacing: 15.0
height_range: [0.9, 4.0]
max_turn: 2.0
max_climb: 0.4
gate_size: [1.0, 1.0]
gate_scale: [1.0, 1.5]
split_s_prob: 0.2
split_s_drop: 2.0
min_clearance: 3.0
start_distance: 4.0
start_height: 0.2
world_margin: 3.0
