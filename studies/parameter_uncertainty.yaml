# Does a regulator designed for the nominal ball mass and pendulum length (4.2.1.5:
# M_B = 0.1 kg, l = 0.5 m) still balance when both are off by up to +-30 %?  200 random
# plants, each run with every regulator of 4.2.1 (regulation.yaml, 20 s).  The thesis
# presents MRAC (4.1.2) as needing no identification of the plant's parameters.
name: parameter_uncertainty
description: M_B and l uniformly within +-30 % of nominal, 200 plants, every regulator
scenario: ../scenarios/regulation.yaml
controllers: [state_feedback, mrac, pid, feedback_linearization]
sample:
  n: 200
  seed: 1
  plant.M_B: {uniform: [0.07, 0.13]}
  plant.l: {uniform: [0.35, 0.65]}
metrics: [fell, fall_time_s, max_abs_psi_deg, max_abs_vartheta_deg, rms_psi_window_deg,
          max_abs_V_x, max_cart_offset_window_m]
