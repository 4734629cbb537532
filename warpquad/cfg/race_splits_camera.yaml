# race_splits_plane flown from pixels (issue 24): race_circle_camera's camera, IMU and actor on
# the split-S track, with race_splits_plane's reward.
base: race_splits_plane
devices:
  # as race_circle_camera; a CNN actor takes rsl-rl's update, so no compiled loss
  cpu: {num_envs: 1024, ppo.compile_loss: false, runner.max_iterations: 400}
race:
  obs_acceleration: true
  obs_last_action: true
camera:
  enabled: true
ppo:
  graph_update: false   # the capture covers LeanPPO's MLP update, not a CNN actor's
runner:
  # race_circle_camera's 900 (its seeds took off at 48-57M of 88.5M steps on a GPU). Here it does
  # not fly: seeds 0-2 on an H200 end under one gate per random-start episode with 94-100% crashes
  # (the state policy: 5.8 gates, 1-2%). On a state policy's line this camera sees no gate for 23%
  # of the flight, 93% of the leg to gate 2 (BENCHMARKS.md, issue 24).
  max_iterations: 900
