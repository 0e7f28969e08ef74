# regulation.yaml with a control law of one's own (docs/own-controller.md)
name: regulation_balance
description: Regulation from psi = vartheta = 1.72 deg (4.2.1.5) by the law of balance.py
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
  law: balance.py:Balance   # the file relative to this one, and the class in it
