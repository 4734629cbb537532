# Stage 1 of the recipe: validate PPO on a cart-pole (Gymnasium InvertedPendulum shape)
# with the reference settings: 128 envs, lr 3e-3 (3e-4 x sqrt(128) ~ 3.4e-3), 512 steps per
# env per update (65,536 transitions), minibatch 1024 (64 minibatches), 5 epochs, ~750k steps.
task: cartpole
num_envs: 128
seed: 0
sim:
  physics_dt: 0.02
  substeps: 2          # 0.04 s per step, as in InvertedPendulum
termination:
  episode_length_s: 40.0   # 1,000 steps
cartpole:
  max_angle_rad: 0.2
  max_pos: 1.0
  reset_noise: 0.01
ppo:
  learning_rate: 3.0e-3
  schedule: fixed
  num_learning_epochs: 5
  num_mini_batches: 64
  entropy_coef: 0.0
  # The critic's targets reach ~100 (+1 per step, gamma 0.99): clipping value updates to
  # +-0.2 per iteration holds it back. Ablations in BENCHMARKS.md.
  use_clipped_value_loss: false
  gamma: 0.99
  lam: 0.95
policy:
  actor_hidden_dims: [64, 64]
  critic_hidden_dims: [64, 64]
  # Balancing needs |action| ~ 0.05: starting at std 1 spends most of the budget on shrinking it.
  init_std: 0.3
  # rsl-rl updates the normaliser after the first PPO update; on obs of scale 0.01 that rescales
  # the inputs the freshly trained policy sees by ~100x. Raw obs learn 10x faster here.
  obs_normalization: false
runner:
  num_steps_per_env: 512
  max_iterations: 12
  save_interval: 6
  goal_episode_length: 950
  goal_min_episodes: 100   # ~65 episodes finish per iteration near the cap
