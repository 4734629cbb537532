# Held-out course (bench/make_heldout.py): a race_random_plane level, generator seed 901002.
name: room_open_901002
loop: false
gates:
  - {position: [1.013, -0.631, 0.762], quat: [0.2743320450519236, 0.0, 0.0, 0.9616350290300523], size: [0.4, 0.4]}
  - {position: [-0.785, 0.486, 0.651], quat: [0.2751072195353578, 0.0, 0.0, 0.961413551890925], size: [0.4, 0.4]}
  - {position: [-1.693, 1.053, 0.485], quat: [0.275882215213515, 0.0, 0.0, 0.9611914498833642], size: [0.4, 0.4]}
start_position: [1.693, -1.053, 0.1]
start_quat: [0.2743320450519236, 0.0, 0.0, 0.9616350290300523]
world_low: [-2.5, -1.5, 0.0]
world_high: [2.5, 1.5, 2.7]
