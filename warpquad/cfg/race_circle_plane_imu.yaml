# race_circle_plane with the accelerometer and the last action in its observation: exactly the
# critic group of race_circle_camera, so a policy of this task can teach the pixel policy
# (issue 24's teacher-student route):
#   python train.py --task race_circle_plane_imu
#   python train.py --task race_circle_camera --teacher runs/race_circle_plane_imu/<run>/model_149.pt \
#     --max-iterations 100                      # the student imitates it on its own rollouts
#   python train.py --task race_circle_camera --init-from runs/race_circle_camera/<run>/model_99.pt
#                                               # PPO fine-tuning, the critic from the teacher's
base: race_circle_plane
race:
  obs_acceleration: true
  obs_last_action: true
