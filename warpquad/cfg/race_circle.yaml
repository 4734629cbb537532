# Stage 3 of the recipe: chain the gates of the circle track (8 gates, r = 3 m).
# Random start gate on every reset; the next gate's position is in the observation (16-d).
task: race
num_envs: 4096
# On 2 CPU cores (BENCHMARKS.md, bench/sweep.py, LeanPPO): 1,024 envs, 8 minibatches and a KL
# target of 0.02 reach the goal in 50 / 48 / 42 s (seeds 0-2) against 62 / 73 / 66 s for 2,048
# envs and 16 minibatches. Tuned for this task only: the variants below it keep 4,096 envs, 16
# minibatches and 0.01 (their own `devices:` says so).
devices:
  cpu:
    num_envs: 1024
    ppo.desired_kl: 0.02
    ppo.num_mini_batches: 8
seed: 0
vehicle: cf2
sim:
  physics_dt: 0.005
  substeps: 4
termination:
  episode_length_s: 8.0        # 400 steps; the world box comes from the track
race:
  track: circle
  gate_radius: 0.5             # not given by the recipe; 0.3 m learned far slower (issue probe)
  start_gate: random
  # A fifth of the resets take off from the track's start pose (0.2 m up, 1.3 m below gate 0), the
  # pose a race and play.py begin with. Without it the final checkpoint of a default run held
  # ~1.6 m from gate 0 for the whole 24 s rollout (as reported, seeds 0 and 1); with it (seed 0,
  # BENCHMARKS.md) the final checkpoint flies 54 gates in 24 s from the start pose.
  start_pose_prob: 0.2
reward:
  progress: 1.0
  orientation: -0.2
  crash: -5.0
  alive: 0.1
  gate_bonus: 5.0             # on passing the target gate
ppo:
  learning_rate: 1.0e-3
  schedule: adaptive
  num_learning_epochs: 5
  # 16 minibatches (4x the gradient steps of 4) kept the action std high enough to leave the
  # hover optimum for the gates; with 4 the policy hovered safely and stopped (issue probe).
  num_mini_batches: 16
  entropy_coef: 0.005
  # rsl-rl's losses with less per-minibatch work: 1.45x faster updates on the CPU, goal in 68 s
  # instead of 93 s (median of 3 seeds, same env steps; BENCHMARKS.md, issue 22)
  lean_update: true
  # Its gradient steps as one CUDA graph: on an H100, race_circle's goal in 6.6-7.0 s instead of
  # 35-42 s and race_random_plane's iteration 4.1x shorter (seeds 0-2, BENCHMARKS.md); the same
  # eager steps on the CPU.
  graph_update: true
policy:
  # Beta actions: with a Gaussian the deterministic final checkpoint of seed 1 flew 4.6 gates per
  # episode (3 gates in the 24 s start-pose rollout) against 18.5 in training, its thrust mean at
  # the +1 bound; with a Beta, seeds 0/1/2 fly 58/64/59 gates in that rollout (BENCHMARKS.md).
  distribution: beta
  actor_hidden_dims: [64, 64]
  critic_hidden_dims: [64, 64]
  init_std: 1.0
  obs_normalization: false
runner:
  num_steps_per_env: 24
  max_iterations: 150
  save_interval: 25
  goal_crash_rate: 0.05
  goal_gates_passed: 3.71
