# The carts' drives of thesis 6.2 under the trackers of 4.2.2, mpc and universal_tracking
# (plant/drives.py, docs/drives.md): circle_ramp.yaml's ramp (10-30 s, Table 4.1) and
# circle of R = 5 cm, with omega = 2 rad/s (4.2.2.5, constant), omega = 0.01 (t - 30) + 0.5
# rad/s (4.2.2.5, varying) and omega = 0.5 rad/s (slow: the stepper's lowest step rate,
# 2.5 cm/s, 500 full steps/s); 60 s instead of 120 s (the window, t > 30 s, is the first
# 30 s of the circle), rows every 1 ms for the cart's jerk.  54 cases, about 10 min on 2
# cores.  The regulators: drives.yaml.
name: drives_tracking
description: Identified, stepper and servo drives on three circles under every tracker (60 s)
scenario: ../scenarios/circle_ramp.yaml
controllers: [state_feedback_tracking, mrac_tracking, robust_tracking,
              feedback_linearization_mrac, mpc, universal_tracking]
stop_time: 60.0
vary:
  plant.drive: [identified, stepper, servo]
  reference:
    - {kind: ramp_circle, radius: 0.05, omega: 2.0, omega_rate: 0.0}
    - {kind: ramp_circle, radius: 0.05, omega: 0.5, omega_rate: 0.01}
    - {kind: ramp_circle, radius: 0.05, omega: 0.5, omega_rate: 0.0}
  output_interval: [0.001]
metrics: [fell, max_abs_psi_deg, max_abs_vartheta_deg, rms_psi_window_deg,
          rms_vartheta_window_deg, rms_psi_above_10Hz_window_deg,
          rms_vartheta_above_10Hz_window_deg, rms_tracking_error_window_m,
          max_tracking_error_window_m, rms_cart_jerk_window_m_s3, max_abs_V_x, lost_steps]
