# The carts' drives of thesis 6.2 under the regulators of 4.2.1: the identified first-order
# motor/cart models (3.37)/(3.38), the rig's stepping motors and the servo motors 6.2
# proposes (plant/drives.py, docs/drives.md).  regulation.yaml (4.2.1.5: psi = vartheta =
# 1.72 deg, 8 ms camera frames and delay), 20 s; the rows every 1 ms so that the angles'
# part above 10 Hz and the cart's jerk are seen up to 500 Hz.  The trackers:
# drives_tracking.yaml.  12 cases, about 1 min on 2 cores.
name: drives
description: Identified, stepper and servo drives under every regulator (regulation.yaml, 20 s)
scenario: ../scenarios/regulation.yaml
controllers: [pid, state_feedback, feedback_linearization, mrac]
vary:
  plant.drive: [identified, stepper, servo]
  output_interval: [0.001]
metrics: [fell, max_abs_psi_deg, max_abs_vartheta_deg, rms_psi_window_deg,
          rms_vartheta_window_deg, rms_psi_above_10Hz_window_deg,
          rms_vartheta_above_10Hz_window_deg, rms_cart_jerk_window_m_s3,
          max_cart_offset_window_m, max_abs_V_x, lost_steps]
