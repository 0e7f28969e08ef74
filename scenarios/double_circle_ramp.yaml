# Tracking with the double 3D inverted pendulum (thesis 6.2, docs/double-pendulum.md):
# Table 4.1's ramp to (R, 0) between 10 and 30 s, then the circle of radius R = 0.05 m at
# omega = 2 rad/s (4.2.2.5), from the lower link at 1 deg and the upper at 0.5 deg, with
# the camera's 8 ms sampling and 8 ms latency. The state feedback tracker follows the
# circle with a phase lag of about 110 deg (its slowest closed-loop poles are at 3.1 1/s).
name: double_circle_ramp
description: Double pendulum, Table 4.1 ramp then circle at 2 rad/s (4.2.2.5), camera in the loop
stop_time: 60.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  initial: {psi_deg: 1.0, vartheta_deg: 1.0, psi_2_deg: 0.5, vartheta_2_deg: 0.5}
camera:
  period: 0.008
  delay: 0.008
reference:
  kind: ramp_circle
  radius: 0.05      # R (4.2.2.5)
  omega: 2.0        # rad/s, constant case (4.2.2.5)
  omega_rate: 0.0
controller:
  name: double_state_feedback_tracking
