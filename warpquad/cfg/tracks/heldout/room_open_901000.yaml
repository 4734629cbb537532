# Held-out course (bench/make_heldout.py): a race_random_plane level, generator seed 901000.
name: room_open_901000
loop: false
gates:
  - {position: [-1.288, -0.888, 1.332], quat: [0.9979353895625935, 0.0, 0.0, 0.06422583793579291], size: [0.4, 0.4]}
  - {position: [0.539, -0.651, 1.47], quat: [0.9722228130862535, 0.0, 0.0, 0.23405726161487048], size: [0.4, 0.4]}
  - {position: [2.082, 0.99, 1.597], quat: [0.917825921481956, 0.0, 0.0, 0.3969830951763542], size: [0.4, 0.4]}
start_position: [-2.082, -0.99, 0.1]
start_quat: [0.9979353895625935, 0.0, 0.0, 0.06422583793579291]
world_low: [-2.5, -1.5, 0.0]
world_high: [2.5, 1.5, 2.7]
