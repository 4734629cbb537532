# Stage 3 of the recipe: the split-S track (7 gates, the dive between gates 4 and 5), with
# race_circle's reward and PPO ("same reward and hyperparameters as circle").
# Random start gate on every reset; the next gate's position is in the observation (16-d).
base: race_circle
devices:
  cpu: {num_envs: 4096, ppo.desired_kl: 0.01, ppo.num_mini_batches: 16}   # race_circle's CPU setting is tuned for it alone
race:
  track: split_s
  # The start-pose take-offs (start_pose_prob 0.2, from race_circle): the issue report had 8 gates
  # and a crash in the 24 s start-pose rollout without them; with them and no alive bonus seeds
  # 0/1/2 fly 14/14/15 gates, no crash (BENCHMARKS.md).
reward:
  # The recipe's +0.1 per step makes hovering short of a 10 m leg a safe optimum: seed 1 stalled
  # at ~1 gate per episode and crashed in its 24 s rollout. Without it seed 1's final checkpoint
  # flies 14 gates in 24 s, no crash (BENCHMARKS.md).
  alive: 0.0
runner:
  max_iterations: 400
  goal_gates_passed: 3.55
