# The recipe's circle: 8 gates, one every 45 deg on a 3.0 m radius, z_k = 1.5 + 0.5 sin(2 theta_k),
# flown counter-clockwise, each gate facing along the tangent (yaw = theta_k + 90 deg).
# 1.0 m x 1.0 m openings.
name: circle
loop: true
gates:
  - {position: [3.0, 0.0, 1.5], quat: [0.707107, 0.0, 0.0, 0.707107], size: [1.0, 1.0]}
  - {position: [2.12132, 2.12132, 2.0], quat: [0.382683, 0.0, 0.0, 0.92388], size: [1.0, 1.0]}
  - {position: [0.0, 3.0, 1.5], quat: [0.0, 0.0, 0.0, 1.0], size: [1.0, 1.0]}
  - {position: [-2.12132, 2.12132, 1.0], quat: [-0.382683, 0.0, 0.0, 0.92388], size: [1.0, 1.0]}
  - {position: [-3.0, 0.0, 1.5], quat: [-0.707107, 0.0, 0.0, 0.707107], size: [1.0, 1.0]}
  - {position: [-2.12132, -2.12132, 2.0], quat: [-0.92388, 0.0, 0.0, 0.382683], size: [1.0, 1.0]}
  - {position: [-0.0, -3.0, 1.5], quat: [-1.0, 0.0, 0.0, 0.0], size: [1.0, 1.0]}
  - {position: [2.12132, -2.12132, 1.0], quat: [-0.92388, 0.0, 0.0, -0.382683], size: [1.0, 1.0]}
start_position: [3.0, -1.0, 0.2]
start_quat: [0.707107, 0.0, 0.0, 0.707107]
world_low: [-5.0, -5.0, 0.0]
world_high: [5.0, 5.0, 3.5]
