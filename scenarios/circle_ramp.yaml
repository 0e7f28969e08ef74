# Tracking problem of thesis 4.2.2.5, constant angular velocity: Table 4.1's ramp to
# (R, 0) between 10 and 30 s, then the circle of radius R = 0.05 m at omega = 2 rad/s.
name: circle_ramp
description: Table 4.1 ramp to (R, 0), then the circle at omega = 2 rad/s (4.2.2.5)
stop_time: 120.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  initial: {psi_deg: 1.72, vartheta_deg: 1.72}   # as in 4.2.1.5 (4.2.2.5)
camera:
  period: 0.008
  delay: 0.008
reference:
  kind: ramp_circle
  radius: 0.05      # R (4.2.2.5)
  omega: 2.0        # rad/s, constant case (4.2.2.5)
  omega_rate: 0.0
controller:
  name: robust_tracking
