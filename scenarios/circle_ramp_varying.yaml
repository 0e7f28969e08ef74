# Tracking problem of thesis 4.2.2.5, varying angular velocity:
# omega(t) = 0.01 (t - 30) + 0.5 rad/s on the circle (the conclusion's 0.1 t + 0.5 is a
# misprint, docs/thesis-reproduction.md); the phase is the integral of omega.
name: circle_ramp_varying
description: Table 4.1 ramp, then the circle with omega = 0.01 (t - 30) + 0.5 rad/s (4.2.2.5)
stop_time: 120.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  initial: {psi_deg: 1.72, vartheta_deg: 1.72}
camera:
  period: 0.008
  delay: 0.008
reference:
  kind: ramp_circle
  radius: 0.05
  omega: 0.5        # rad/s at t = 30 s
  omega_rate: 0.01  # rad/s^2
controller:
  name: feedback_linearization_mrac
