# race_splits through oriented gates (issue 10): a pass is a forward crossing of the gate's
# opening, tested on every physics substep; the 0.1 m frames of all gates are crashes. The
# policy also sees the next two gates' corners in its body frame and its body-frame velocity.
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
  start_gate: random
  # A fifth of the resets take off from the track's start pose, the pose a race and play.py begin
  # with (as race_splits).
  start_pose_prob: 0.2
  gate_mode: plane
  gate_border: 0.1
  obs_next_next_gate: true
  obs_gate_frame: true
  obs_body_velocity: true
reward:
  progress: 1.0
  orientation: -0.2
  crash: -5.0
  alive: 0.0                  # as race_splits: +0.1 per step made hovering short of a leg the optimum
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
  obs_normalization: true     # metres of corners and m/s of velocity side by side
runner:
  num_steps_per_env: 24
  # 600, not race_splits' 400: at 400 the final checkpoints of seeds 0-2 crashed in 0 / 1 / 18% of
  # random-start episodes (seed 2 on the split-S dive after a slow start); run on to 600, all three
  # crash in <= 0.5% of 400 and fly more gates (BENCHMARKS.md).
  max_iterations: 600
  save_interval: 25
  goal_crash_rate: 0.05
  goal_gates_passed: 3.55
