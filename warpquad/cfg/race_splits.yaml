# Stage 3 of the recipe: the split-S track (7 gates, the dive between gates 4 and 5).
# Random start gate on every reset; the next gate's position is in the observation (16-d).
task: race
num_envs: 4096
seed: 0
vehicle: cf2
sim:
  physics_dt: 0.005
  substeps: 4
termination:
  episode_length_s: 8.0        # 400 steps; the world box comes from the track
race:
  track: split_s
  gate_radius: 0.5             # not given by the recipe; 0.3 m learned far slower (issue probe)
  start_gate: random
  # A fifth of the resets take off from the track's start pose, the pose a race and play.py begin
  # with (the issue report had 8 gates and a crash in the 24 s start-pose rollout without it; with it
  # and no alive bonus seeds 0/1/2 fly 14/14/15 gates, no crash: BENCHMARKS.md).
  start_pose_prob: 0.2
reward:
  progress: 1.0
  orientation: -0.2
  crash: -5.0
  # The recipe's +0.1 per step makes hovering short of a 10 m leg a safe optimum: seed 1 stalled
  # at ~1 gate per episode and crashed in its 24 s rollout. Without it seed 1's final checkpoint
  # flies 14 gates in 24 s, no crash (BENCHMARKS.md).
  alive: 0.0
  gate_bonus: 5.0             # on passing the target gate
ppo:
  learning_rate: 1.0e-3
  schedule: adaptive
  num_learning_epochs: 5
  # 16 minibatches (4x the gradient steps of 4) kept the action std high enough to leave the
  # hover optimum for the gates; with 4 the policy hovered safely and stopped (issue probe).
  num_mini_batches: 16
  entropy_coef: 0.005
policy:
  # Beta actions, as race_circle (a Gaussian mean at the action bound flies differently
  # deterministically than its clipped samples did in training).
  distribution: beta
  actor_hidden_dims: [64, 64]
  critic_hidden_dims: [64, 64]
  init_std: 1.0
  obs_normalization: false
runner:
  num_steps_per_env: 24
  max_iterations: 400
  save_interval: 25
  goal_crash_rate: 0.05
  goal_gates_passed: 3.55
