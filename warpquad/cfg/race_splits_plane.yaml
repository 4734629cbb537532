# race_splits through oriented gates (issue 10): a pass is a forward crossing of the gate's
# opening, tested on every physics substep; the 0.1 m frames of all gates are crashes. The
# policy also sees the next two gates' corners in its body frame and its body-frame velocity
# (race_circle_plane's gate rule and observation on race_splits' track and reward).
base: race_circle_plane
race:
  track: split_s
reward:
  alive: 0.0                  # as race_splits: +0.1 per step made hovering short of a leg the optimum
devices:
  # The minibatch loss through torch.compile: the update 1.5x faster on 2 CPU cores, for ~30 s of
  # compiling in the first update (BENCHMARKS.md, issue 22). Not measured on a GPU yet.
  cpu: {ppo.compile_loss: true}   # merged into race_circle_plane's CPU settings
runner:
  # 500: with rsl-rl's update, 400 iterations left seed 2 crashing in 18% of random-start episodes
  # (the split-S dive) where 600 fixed it; with LeanPPO and the compiled loss the checkpoints at 500
  # meet the racing bar on seeds 0-2 (1-2% crashes, a lap from every perturbed start pose), and the
  # whole run fits 15 minutes on 2 CPU cores (BENCHMARKS.md).
  max_iterations: 500
  goal_gates_passed: 3.55
