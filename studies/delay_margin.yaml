# How much camera latency each regulator of 4.2.1 tolerates: regulation.yaml (4.2.1.5,
# psi = vartheta = 1.72 deg, 8 ms frames) with the camera's delay from 0 to 48 ms in
# 2 ms steps (the thesis's camera has about 8 ms, 6.2), 10 s each.
name: delay_margin
description: Camera latency 0-48 ms for every regulator (regulation.yaml, 10 s)
scenario: ../scenarios/regulation.yaml
controllers: [pid, state_feedback, feedback_linearization, mrac]
stop_time: 10.0
vary:
  camera.delay: {start: 0.0, stop: 0.048, step: 0.002}
metrics: [fell, fall_time_s, max_abs_psi_deg, max_abs_vartheta_deg, rms_psi_window_deg,
          max_abs_V_x, max_cart_offset_window_m]
