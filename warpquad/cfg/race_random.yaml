# One policy for many tracks: 1,024 procedurally generated courses (warpquad.trackgen) in four
# difficulty levels, never circle or split_s themselves; evaluate it on those (or any track) with
#   python play.py --checkpoint RUN/model_<it>.pt --track circle --episodes 100
# Every reset draws the env's track (level by the learning-progress curriculum, then a track of
# the level uniformly), a random start gate or, a fifth of the time, the track's start pose.
# The observation is what carries over between layouts: gates relative to the drone, the next
# two of them, their opening corners in the body frame and the body-frame velocity (46-d).
# The levels are drawn so that circle- and split_s-like layouts are inside the distribution:
# circle (8 gates 2.35 m apart, 45 deg turns, 12 deg climbs, 1-2 m up) meets the limits of level
# 1, split_s (legs of 8.2-13.5 m, turns to 148 deg, a 1.98 m split-S dive, 1.05-3.7 m up) those
# of level 3 (tests/test_multitrack.py checks both).
# race_circle_plane's observation (gates relative to the drone, see below) with the recipe's
# sphere gate rule and race_splits' reward.
base: race_circle_plane
devices:
  # On 2 CPU cores: 2,048 envs and 8 minibatches (6,144 samples each, as the GPU's 4,096 / 16) halve
  # an iteration, the compiled loss makes the update 1.5x faster, and 800 iterations meet the bar
  # on 3 seeds where 600 of 4,096 envs missed the split-S on seed 0; about 17 min a run (BENCHMARKS.md,
  # issue 22). The GPU keeps 4,096 envs and 600 iterations.
  cpu: {num_envs: 2048, ppo.num_mini_batches: 8, ppo.desired_kl: 0.01, ppo.compile_loss: true,
        runner.max_iterations: 800}
race:
  track: null                  # the generator's tracks instead
  generator:
    # Level 0: short open courses, gentle turns (success: flown to the last gate).
    - {num_tracks: 256, seed: 0, loop: false, n_gates: [3, 5], min_spacing: 2.0, max_spacing: 5.0,
       height_range: [0.6, 2.5], max_turn: 0.8, max_climb: 0.3, gate_size: [1.0, 1.0]}
    # Level 1: small loops at circle scale (success: a full lap in an episode).
    - {num_tracks: 256, seed: 10000, loop: true, n_gates: [6, 10], min_spacing: 2.0, max_spacing: 4.0,
       height_range: [0.6, 2.5], max_turn: 1.31, max_climb: 0.35, gate_size: [1.0, 1.0]}
    # Level 2: long open courses with sharp turns and split-S pairs.
    - {num_tracks: 256, seed: 20000, loop: false, n_gates: [5, 8], min_spacing: 3.0, max_spacing: 12.0,
       height_range: [0.8, 4.0], max_turn: 1.75, max_climb: 0.4, gate_size: [1.5, 1.5],
       split_s_prob: 0.3, split_s_drop: 1.98, min_clearance: 3.0, start_distance: 3.0, world_margin: 3.0}
    # Level 3: large loops at split_s scale, hairpins and split-S pairs.
    - {num_tracks: 256, seed: 30000, loop: true, n_gates: [6, 9], min_spacing: 4.0, max_spacing: 13.5,
       height_range: [0.8, 4.0], max_turn: 2.6, max_climb: 0.4, gate_size: [1.5, 1.5],
       split_s_prob: 0.3, split_s_drop: 1.98, min_clearance: 3.0, start_distance: 3.0, world_margin: 3.0}
  curriculum: progress         # uniform: the ablation
  curriculum_interval: 10
  curriculum_floor: 0.02
  gate_mode: sphere            # the recipe's gate rule
  gate_radius: 0.5
  obs_relative_gate: true
reward:
  alive: 0.0                   # as race_splits: on split_s-scale legs a +0.1 alive bonus made holding
                               # short of a gate worth more than passing it (BENCHMARKS.md)
ppo:
  # Keeps each Beta action dimension off the flat uniform, where softplus passes no gradient and
  # 85-86% of the default's crashes on its own courses began (seeds 0, 1). On the CPU default,
  # seeds 0-2: every last checkpoint laps the split-S from the start pose, where without it seed 2
  # crashed after two gates from every start pose (BENCHMARKS.md, issue 22).
  beta_floor: -2.0
policy:
  actor_hidden_dims: [128, 128]
  critic_hidden_dims: [128, 128]
runner:
  # 600 (the GPU's; the CPU trains 800, above), not 400: at 400 seed 1 had not converged (level-3
  # success 0.47) and crashed into the floor in 70% of the split_s random starts; at 600 every seed
  # met the zero-shot bar with rsl-rl's update (BENCHMARKS.md).
  max_iterations: 600
  save_interval: 50
  goal_crash_rate: null        # no goal: the bar is the zero-shot evaluation on circle and split_s
  goal_gates_passed: null
