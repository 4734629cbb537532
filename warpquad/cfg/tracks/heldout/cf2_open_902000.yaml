# Held-out course (bench/make_heldout.py): a race_random_plane level, generator seed 902000.
name: cf2_open_902000
loop: false
gates:
  - {position: [-1.896, 2.126, 2.363], quat: [0.9880939996019643, 0.0, 0.0, -0.15385138267364826], size: [1.0, 1.0]}
  - {position: [1.074, 1.178, 2.39], quat: [0.9417860958337554, 0.0, 0.0, -0.3362126554640866], size: [1.0, 1.0]}
  - {position: [3.134, -2.521, 2.127], quat: [0.8621389117541846, 0.0, 0.0, -0.5066719815021454], size: [1.0, 1.0]}
start_position: [-3.134, 2.521, 0.2]
start_quat: [0.9880939996019643, 0.0, 0.0, -0.15385138267364826]
world_low: [-4.7, -4.1, 0.0]
world_high: [4.7, 4.1, 3.9]
