# race_random_plane with 4x the training courses (issue 25, BENCHMARKS.md): 1,024 generated courses
# per level instead of 256 (8,192 in all), same presets and limits, seeds far from the held-out set's
# (900000+). Asks whether the held-out courses a policy fails at 0% come from too few courses seen.
#   python train.py --task bench/configs/race_random_plane_tracks1024.yaml --device cpu
base: race_random_plane
race:
  generator:
    - {preset: room, num_tracks: 1024, seed: 40000, loop: true}
    - {preset: room, num_tracks: 1024, seed: 50000, loop: false}
    - {num_tracks: 1024, seed: 0, loop: false, n_gates: [3, 5], min_spacing: 2.0, max_spacing: 5.0,
       height_range: [0.6, 2.5], max_turn: 0.8, max_climb: 0.3, gate_size: [1.0, 1.0]}
    - {num_tracks: 1024, seed: 10000, loop: true, n_gates: [6, 10], min_spacing: 2.0, max_spacing: 4.0,
       height_range: [0.6, 2.5], max_turn: 1.31, max_climb: 0.35, gate_size: [1.0, 1.0]}
    - {preset: studio, num_tracks: 1024, seed: 60000, loop: true}
    - {preset: hall, num_tracks: 1024, seed: 70000, loop: false}
    - {num_tracks: 1024, seed: 30000, loop: true, n_gates: [6, 9], min_spacing: 4.0, max_spacing: 13.5,
       height_range: [0.8, 4.0], max_turn: 2.6, max_climb: 0.4, gate_size: [1.5, 1.5],
       split_s_prob: 0.3, split_s_drop: 1.98, min_clearance: 3.0, start_distance: 3.0, world_margin: 3.0,
       start_distance_max: 8.0, start_bearing_deg: 45.0}
    - {preset: course40, num_tracks: 1024, seed: 80000, loop: false}
