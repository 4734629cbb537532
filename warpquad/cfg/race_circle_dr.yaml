# race_circle with domain randomisation (issue 11): the same track, reward and PPO, flown on a
# vehicle redrawn at every reset, with first-order motors, a random action delay and sensor noise.
# The ranges cover the robustness sets of `play.py --perturb all` (warpquad/evaluation.py): mass
# +-20%, thrust -15%, motor time constant x2, a 20 ms delay, sensor noise and gyro bias.
# The observation is race_circle's (no accelerometer or last action): the controller's thrust
# adaptation below tells a heavy or weak vehicle from a nominal one, so the policy need not.
# Beta actions, as race_circle: the Gaussian DR policy's thrust mean sat at the +1 bound, and
# deterministically the light vehicle climbed over the low gates (18% of its nominal gates).
base: race_circle
devices:
  cpu: {num_envs: 4096, ppo.desired_kl: 0.01, ppo.num_mini_batches: 16}   # race_circle's CPU setting is tuned for it alone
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
runner:
  max_iterations: 250
