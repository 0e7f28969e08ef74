# Regulation with the table and the camera each inclined by about 1 deg (thesis 3.2.2,
# 5.1). The plant's angles include the camera inclinations, psi = psi' + theta and
# vartheta = vartheta' + gamma (3.19), where psi', vartheta' are measured from gravity; the
# pendulum is balanced when psi' = vartheta' = 0, i.e. plant psi = theta, vartheta = gamma.
# The camera calibrates itself as in 5.1 at initialisation (pattern on the inclined cart
# case, translation (5.6)/(5.7)), so its measured angles are psi', vartheta' and the state
# feedback regulating them to zero balances the pendulum upright w.r.t. gravity.
# The camera must be told the table's inclination (alpha, beta) to place the pattern.
name: tilted
description: Regulation with table and camera inclined by 1 deg, camera calibrated (5.1)
stop_time: 20.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  alpha_deg: 1.0
  beta_deg: 0.8
  theta_deg: 1.0
  gamma_deg: -0.9
  # 1.72 deg from gravity (4.2.1.5) plus the camera inclinations (3.19).
  initial: {psi_deg: 2.72, vartheta_deg: 0.82}
camera:
  mode: image
  period: 0.008
  delay: 0.008
  alpha_deg: 1.0
  beta_deg: 0.8
  theta_deg: 1.0
  gamma_deg: -0.9
reference:
  kind: regulation
controller:
  name: state_feedback
