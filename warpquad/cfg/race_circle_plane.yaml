# race_circle through oriented gates (issue 10): a pass is a forward crossing of the 1 m x 1 m
# opening, tested on every physics substep; the 0.1 m frames of all gates are crashes. The
# policy also sees the next two gates' corners in its body frame and its body-frame velocity.
base: race_circle
devices:
  cpu: {num_envs: 4096, ppo.desired_kl: 0.01, ppo.num_mini_batches: 16}   # race_circle's CPU setting is tuned for it alone
race:
  gate_mode: plane
  gate_border: 0.1
  obs_next_next_gate: true
  obs_gate_frame: true
  obs_body_velocity: true
policy:
  obs_normalization: true     # metres of corners and m/s of velocity side by side
