# Regulation of the double 3D inverted pendulum (thesis 6.2, docs/double-pendulum.md):
# balance both links and keep the cart at the centre of the table, starting from the lower
# link at 1 deg and the upper at 0.5 deg, with the camera's 8 ms sampling and 8 ms latency
# in the loop. The controller brings its own plant (DoublePendulum3D) and camera
# (DoubleCamera, geometric mode); the run stops if any of the four angles passes 30 deg.
name: double_regulation
description: Double pendulum regulation from 1 deg / 0.5 deg, camera in the loop (6.2)
stop_time: 20.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  initial: {psi_deg: 1.0, vartheta_deg: 1.0, psi_2_deg: 0.5, vartheta_2_deg: 0.5}
camera:
  period: 0.008   # one frame every 8 ms (6.2)
  delay: 0.008    # ~8 ms from capture to measured angles (6.2)
reference:
  kind: regulation
controller:
  name: double_state_feedback
