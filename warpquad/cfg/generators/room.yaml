# room: a Crazyflie in a 5 x 3 x 2.7 m room whose walls are the crash box: 3-6 gates of 0.4-0.6 m,
# 1-2.5 m apart, 0.42-1.8 m up (the largest gate's frame, with a 0.1 m border, clears the floor),
# hairpins (a 3-gate loop needs 135 deg turns), taking off from the floor 0.8 m before gate 0.
arena: [5.0, 3.0, 2.7]
n_gates: [3, 6]
min_spacing: 1.0
max_spacing: 2.5
height_range: [0.42, 1.8]
max_turn: 2.4
max_climb: 0.5
gate_size: [0.4, 0.4]
gate_scale: [1.0, 1.5]
min_clearance: 0.9
start_distance: 0.8
start_height: 0.1
world_margin: 0.4
