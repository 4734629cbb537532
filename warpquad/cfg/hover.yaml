# Stage 2 of the recipe: fly to a fixed target with CTBR actions.
# Select one of the three targets with --set hover.target_index=1 (or 2).
task: hover
num_envs: 4096
# Per-device settings, chosen by measured time to threshold (BENCHMARKS.md, bench/sweep.py): on 2
# CPU cores the PPO update costs per sample, so a smaller batch makes more updates per sample:
# 1,024 envs reached the goal in 45.3 s (median of 3 seeds) against 114-160 s for 4,096, and 512
# envs with a KL target of 0.02 (bigger adaptive steps) in 28.0 s. 200 iterations of 512 envs are
# the 2.46M env steps of 100 of 1,024 (the slowest seed reached the goal at iteration 121).
# A discount of 0.97 instead of 0.99 reached it at iterations 52 / 53 / 56 instead of 73 / 84 /
# 121 (0.98: 64-71; 0.95 never: it hovers where it starts). The GPU keeps 0.99 until measured.
# Twice the progress weight reached it at iterations 45 / 50 / 42 (seeds 0-2) and 49 / 48 / 45
# (seeds 3-5) instead of 51 / 52 / 55 and 70 / 70 / 63, and the last checkpoints hover 0.01-0.02 m
# from the target instead of 0.07-0.08 m; 3.0 ended one run at 3% crashes, 5.0 never reached it.
devices:
  cpu:
    num_envs: 512
    ppo.desired_kl: 0.02
    ppo.gamma: 0.97
    reward.progress: 2.0
    runner.max_iterations: 200
seed: 0
vehicle: cf2
sim:
  physics_dt: 0.005   # 200 Hz physics
  substeps: 4         # 50 Hz policy
termination:
  episode_length_s: 8.0         # 400 policy steps
  world_low: [-3.0, -3.0, 0.0]  # z < 0: hit the floor
  world_high: [3.0, 3.0, 3.0]
hover:
  targets: [[0.0, 0.0, 1.0], [1.0, -1.0, 1.5], [-1.0, 1.0, 0.5]]
  target_index: 0
reward:
  progress: 1.0
  orientation: -0.2
  crash: -5.0
  alive: 0.1
reset:
  pos_low: [-1.0, -1.0, 0.5]
  pos_high: [1.0, 1.0, 1.5]
  max_tilt_rad: 0.3
  max_yaw_rad: 3.14159
  max_lin_vel: 0.5
  max_ang_vel: 1.0
ppo:
  # LeanPPO (rsl-rl's losses, less work per minibatch): on the CPU it reached the goal at iterations
  # 46-49 (seeds 0-5) against rsl-rl's update's 47-52, 1.20x sooner (mujoco-warp 4.0.1). On a GPU
  # its update is captured once as a CUDA graph and replayed (on the CPU the same steps run
  # eagerly): an H100 reached the goal in 4.1 / 4.6 / 3.1 s against 13.1 / 14.1 / 11.1 s with
  # rsl-rl's update (seeds 0-2).
  lean_update: true
  graph_update: true
  learning_rate: 1.0e-3
  schedule: adaptive
  num_learning_epochs: 5
  num_mini_batches: 4
  entropy_coef: 0.005
  gamma: 0.99
  lam: 0.95
policy:
  actor_hidden_dims: [64, 64]
  critic_hidden_dims: [64, 64]
  # Ablations (BENCHMARKS.md): std 1.0 -> 0.13 m at 9.8M steps; 0.5 reaches 0.10 m by ~6M.
  init_std: 0.5
  # Hover observations are O(1) already; rsl-rl's normaliser only starts after the first update.
  obs_normalization: false
runner:
  num_steps_per_env: 24
  max_iterations: 100
  save_interval: 25
  goal_crash_rate: 0.01
  goal_final_distance: 0.10
