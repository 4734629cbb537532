# One policy through real gates on tracks it never saw (issue 25): race_random's generated
# courses flown through oriented gates (a pass is a forward crossing of the opening, the 0.1 m
# frames are crashes), over a distribution from a Crazyflie room with 0.4 m gates to 40 m
# courses: gate openings 0.4-1.5 m, arenas whose walls are the crash box, climbs and dives to
# gates near the floor, take-offs from the floor, open and closed courses. Evaluate it on any
# list of tracks, e.g. the held-out set (generator seeds no level below uses):
#   python bench/track_eval.py --checkpoint RUN/model_<it>.pt --track circle --track split_s \
#     --track warpquad/cfg/tracks/heldout --episode-s 20
# The observation is race_random's: gates relative to the drone, the next two of them, their
# opening corners in the body frame (which carry the gate's size) and the body-frame velocity.
base: race_random
devices:
  # Not race_random's CPU setting (2,048 envs, 800 iterations, the compiled loss): measured there only.
  cpu: {num_envs: 4096, ppo.num_mini_batches: 16, ppo.compile_loss: false, runner.max_iterations: 600}
  # On a GPU samples are nearly free: 4x the envs, 1,000 iterations, crash -15 and the pass-margin
  # reward fail 3.9 / 2.6 / 4.3% of their own courses (seeds 0-2, H100, about 10 minutes a run,
  # three side by side) against 6.9 / 10.5 / 7.5% for 4,096 envs and 600 iterations, fly circle
  # laps at 0.97-0.99x the specialist's, and meet every bar on seeds 1 and 2 (BENCHMARKS.md).
  # 1,500 iterations (8.3 min a run with the captured update) still fail 3.0-4.6% of them.
  cuda: {num_envs: 16384, runner.max_iterations: 1000, reward.crash: -15.0, reward.gate_centre: 2.0}
race:
  gate_mode: plane
  gate_border: 0.1
  # Hard-example replay: within a level, courses are drawn by their recent failure rate (+0.1). Over
  # seeds 0-2 it lifted success on the run's own courses from 88.0 / 81.3 / 87.3% to 90.4 / 91.5 /
  # 89.5% and the held-out mean from 89.7% to 94.9%; it flew the split-S on one seed of three
  # (uniform: two) (BENCHMARKS.md, issue 25).
  track_sampling: failures
  generator:
    # Crazyflie rooms (5 x 3 x 2.7 m, the walls are crashes), 0.4-0.6 m gates, take-off from the floor.
    - {preset: room, num_tracks: 256, seed: 40000, loop: true}
    - {preset: room, num_tracks: 256, seed: 50000, loop: false}
    # race_random's level 0 and 1: open courses and loops at circle scale (1 m gates).
    - {num_tracks: 256, seed: 0, loop: false, n_gates: [3, 5], min_spacing: 2.0, max_spacing: 5.0,
       height_range: [0.6, 2.5], max_turn: 0.8, max_climb: 0.3, gate_size: [1.0, 1.0]}
    - {num_tracks: 256, seed: 10000, loop: true, n_gates: [6, 10], min_spacing: 2.0, max_spacing: 4.0,
       height_range: [0.6, 2.5], max_turn: 1.31, max_climb: 0.35, gate_size: [1.0, 1.0]}
    # Studios and halls (10 x 6 m, 15 x 15 m): 0.4-1.0 m gates, split-S pairs.
    - {preset: studio, num_tracks: 256, seed: 60000, loop: true}
    - {preset: hall, num_tracks: 256, seed: 70000, loop: false}
    # race_random's level 3: loops at split_s scale (1.5 m gates, split-S pairs), each take-off 3-8 m
    # from gate 0 and within 45 deg of its axis (split_s's stands 7.1 m out, 31 deg off): with starts
    # straight behind gate 0, no seed of three flew the split-S from its start pose; with these, two.
    # Every turn sharper than 100 deg is entered in a dive from a higher gate (split_s's first leg):
    # with replay, the split-S was flown on 3 seeds of 3 (H200), against 1 of 3 without the dives.
    - {num_tracks: 256, seed: 30000, loop: true, n_gates: [6, 9], min_spacing: 4.0, max_spacing: 13.5,
       height_range: [0.8, 4.0], max_turn: 2.6, max_climb: 0.4, gate_size: [1.5, 1.5],
       split_s_prob: 0.3, split_s_drop: 1.98, min_clearance: 3.0, start_distance: 3.0, world_margin: 3.0,
       start_distance_max: 8.0, start_bearing_deg: 45.0, dive_prob: 1.0, dive_turn_deg: 100.0}
    # 40 m courses, 1.0-1.5 m gates, climbs and dives to a gate just off the floor.
    - {preset: course40, num_tracks: 256, seed: 80000, loop: false}
reward:
  # No orientation penalty and twice race_random's crash penalty (as the racer's): the recipe's
  # -0.2 |q_xyz| charges every bank and heading, so laps were 1.47-1.54x the specialists' (seeds
  # 0-2); without it and with crash -10 they are 1.15-1.18x and the rooms hold 83% on every seed
  # (BENCHMARKS.md, issue 25).
  orientation: 0.0
  crash: -10.0
ppo:
  # Not race_random's floor: here it removed every collapse and left f where it was (3.6-4.2%, one
  # held-out miss over 3 seeds, as without it; BENCHMARKS.md, issue 25).
  beta_floor: null
termination:
  # 12 s, not 8: a split_s-scale lap (39-68 m) hardly fits 8 s, so level 6's training success stayed
  # near 0 and the progress curriculum starved it (0.23 at the end against 0.56-0.81 with 12 s).
  episode_length_s: 12.0
runner:
  # Fly the mean of the actor over the last 200 iterations (warpquad/training/average.py): the last
  # iterate's held-out success moves 5-20 points between checkpoints 50 iterations apart; the mean
  # lifted it from 79.5 / 75.9 / 89.0% to 85.0 / 97.7 / 92.6% on seeds 0 / 1 / 2 (BENCHMARKS.md).
  actor_average_iterations: 200
