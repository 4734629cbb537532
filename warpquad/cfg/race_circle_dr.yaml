# race_circle with domain randomisation (issue 11): the same track, reward and PPO, flown on a
# vehicle redrawn at every reset, with first-order motors, a random action delay and sensor noise.
# The ranges cover the robustness sets of `play.py --perturb all` (warpquad/evaluation.py): mass
# +-20%, thrust -15%, motor time constant x2, a 20 ms delay, sensor noise and gyro bias.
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
  track: circle
  gate_radius: 0.5             # not given by the recipe; 0.3 m learned far slower (issue probe)
  start_gate: random
  # A fifth of the resets take off from the track's start pose (0.2 m up, 1.3 m below gate 0), the
  # pose a race and play.py begin with. Without it the final checkpoint of a default run held
  # ~1.6 m from gate 0 for the whole 24 s rollout (as reported, seeds 0 and 1); with it (seed 0,
  # BENCHMARKS.md) the final checkpoint flies 54 gates in 24 s from the start pose.
  start_pose_prob: 0.2
  # The observation is race_circle's (no accelerometer or last action): the controller's thrust
  # adaptation below tells a heavy or weak vehicle from a nominal one, so the policy need not.
controller:
  motor_dynamics: true         # cf2 motor_tau 0.03 s, scaled per env below
  # Divide the thrust command by a per-env estimate of measured over commanded specific force (PX4's
  # hover-thrust estimator; firmware that runs the policy needs the same, see the C export's header).
  # Without it the final checkpoints kept 89.7-93% of their nominal gates under mass +20%; with it
  # >= 98% under every robustness set (seeds 0-2, BENCHMARKS.md).
  thrust_adaptation_tau: 0.2
randomize:
  mass: [0.75, 1.25]
  inertia: [0.8, 1.2]
  thrust: [0.85, 1.15]         # per env, centred on nominal
  motor_imbalance: 0.03        # per motor, on top
  motor_tau: [0.5, 2.5]        # 15-75 ms
  kp: [0.8, 1.2]
  drag: [0.0, 0.005]           # N/(m/s) per body axis
  com_offset: 0.002            # m per axis (the arm is 0.04 m)
  action_delay: [0, 2]         # policy steps: 0-40 ms
  rate_bias: 0.05              # rad/s per axis
  obs_noise: {position: 0.02, attitude: 0.01, velocity: 0.1, rates: 0.1}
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
policy:
  # Beta actions, as race_circle: the Gaussian DR policy's thrust mean sat at the +1 bound, and
  # deterministically the light vehicle climbed over the low gates (18% of its nominal gates).
  distribution: beta
  actor_hidden_dims: [64, 64]
  critic_hidden_dims: [64, 64]
  init_std: 1.0
  obs_normalization: false
runner:
  num_steps_per_env: 24
  max_iterations: 250
  save_interval: 25
  goal_crash_rate: 0.05
  goal_gates_passed: 3.71
