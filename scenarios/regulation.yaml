# Regulation problem of thesis 4.2.1.5: balance the pendulum and keep the cart at the
# centre of the table, starting from psi = vartheta = 1.72 deg, with the camera's 8 ms
# sampling and ~8 ms latency in the loop.
name: regulation
description: Regulation from psi = vartheta = 1.72 deg (4.2.1.5), camera in the loop
stop_time: 20.0
step: 0.001            # master communication step [s] (4.2.1.5: sampling time 1 ms)
output_interval: 0.01  # recording interval [s]
seed: 1
plant:
  initial: {psi_deg: 1.72, vartheta_deg: 1.72}   # 4.2.1.5
camera:
  period: 0.008   # one frame every 8 ms (6.2)
  delay: 0.008    # ~8 ms from capture to measured angles (6.2)
reference:
  kind: regulation
controller:
  name: state_feedback
