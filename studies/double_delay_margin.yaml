# How much camera latency the double pendulum's regulator tolerates, with and without the
# prediction of 6.2: double_regulation.yaml (lower link 1 deg, upper 0.5 deg, 8 ms frames)
# with the camera's delay from 8 to 64 ms in 8 ms steps, 10 s each. The controller's
# camera_delay follows the camera's delay (the loop shares it).
name: double_delay_margin
description: Camera latency 8-64 ms, double pendulum, with and without prediction (10 s)
scenario: ../scenarios/double_regulation.yaml
stop_time: 10.0
vary:
  camera.delay: [0.008, 0.016, 0.024, 0.032, 0.04, 0.048, 0.056, 0.064]
  controller.predict: [false, true]
metrics: [fell, fall_time_s, max_abs_psi_deg, max_abs_vartheta_deg, rms_psi_window_deg,
          max_abs_V_x, max_cart_offset_window_m]
