# race_splits through oriented gates (issue 10): a pass is a forward crossing of the gate's
# opening, tested on every physics substep; the 0.1 m frames of all gates are crashes. The
# policy also sees the next two gates' corners in its body frame and its body-frame velocity
# (race_circle_plane's gate rule and observation on race_splits' track and reward).
base: race_circle_plane
race:
  track: split_s
reward:
  alive: 0.0                  # as race_splits: +0.1 per step made hovering short of a leg the optimum
runner:
  # 600, not race_splits' 400: at 400 the final checkpoints of seeds 0-2 crashed in 0 / 1 / 18% of
  # random-start episodes (seed 2 on the split-S dive after a slow start); run on to 600, all three
  # crash in <= 0.5% of 400 and fly more gates (BENCHMARKS.md).
  max_iterations: 600
  goal_gates_passed: 3.55
