# race_circle_plane flown from pixels (issue 24): the actor sees the last 3 frames of a body-fixed
# FPV gate camera (the inner edges of the gates in view), its gyro, accelerometer and last action, and no
# state; the critic sees race_circle_plane's privileged state. PPO trains both (rsl-rl's CNNModel).
base: race_circle_plane
devices:
  # The CNN update dominates on two cores: 1,024 envs and 400 iterations (79 min) fly laps but crash.
  cpu: {num_envs: 1024, runner.max_iterations: 400}
race:
  obs_acceleration: true
  obs_last_action: true
camera:
  enabled: true
ppo:
  graph_update: false   # the capture covers LeanPPO's MLP update, not a CNN actor's
runner:
  # 4,096 envs (a GPU): nearly every episode crashes until the crash rate falls below half at
  # 48-57M steps (seeds 0-2). At 900 iterations (88M steps, 21 min a run on an H100, three side
  # by side) the last checkpoints of seeds 0-2 fly 60-65 gates in 24 s from the start pose without
  # a crash, and 87-94% of the state policy's gates per random start with 1% crashes
  # (BENCHMARKS.md, issue 24).
  max_iterations: 900
