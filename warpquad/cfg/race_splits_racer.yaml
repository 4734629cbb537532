# Lap-time racing (issue 10): the split-S track flown by a 5-inch racer (racer5: 0.75 kg,
# thrust-to-weight 4.6, first-order motors of 33 ms, body drag) through oriented plane gates
# (a pass is a forward crossing of the opening, tested on every physics substep; the frames are
# crashes). The policy sees the next two gates' corners in its body frame (as Swift does) and its
# body-frame velocity. Progress along the course is the main reward, as in the recipe; the
# attitude penalty is off: a racer has to bank and yaw round the course. Seed 0's final
# checkpoint laps in 5.20-5.22 s (5.42 s from the start pose, 100/100 perturbed starts; BENCHMARKS.md).
base: race_splits_plane
devices:
  cpu: {ppo.compile_loss: false}   # its runs were measured with the eager loss; compiling not measured here
vehicle: racer5
termination:
  episode_length_s: 10.0       # 500 steps
controller:
  motor_dynamics: true
  kp: [0.0625, 0.0525, 0.1075] # J / 40 ms: the rate loop's time constant before the motor lag
  f_des_g_range: [0.0, 4.5]    # thrust-to-weight 4.61
  rate_limit_rad_s: [10.0, 10.0, 4.0]  # the Agilicious quad's body-rate bounds (racer5.yaml sources)
race:
  obs_relative_gate: true
reward:
  orientation: 0.0
  crash: -10.0
policy:
  actor_hidden_dims: [128, 128]
  critic_hidden_dims: [128, 128]
runner:
  max_iterations: 400
  save_interval: 50
  goal_gates_passed: 7.0       # a lap (7 gates) per 10 s episode, on average
