# regulation.yaml with the viscous friction that thesis 6.2 asks the model to include: of
# the cart on its ball screw and of the pendulum about its pivot (docs/plant.md, "Friction").
# The friction values are assumptions, not measurements:
# - Ball screws, b_x, b_y [1/s], friction per unit of the equivalent mass of motor and cart:
#   the identified (3.37)/(3.38) already hold the friction present when [Bro06] measured
#   them (damping 1/tau_x = 14.0 1/s, 1/tau_y = 25.0 1/s, 3.3); assumed here is 10 % more
#   damping than identified, b = 0.1 / tau, which lowers each axis' DC gain K and time
#   constant tau by the factor 1 + tau b = 1.1 (3.36).
# - Pivot, b_psi, b_vartheta [N m s/rad]: 0.0024 N m s/rad on each axis, the pivot viscous
#   damping Quanser states for its single-pendulum bearing (IP01/IP02 SIP user manual,
#   Table 6); with M_B l^2 = 0.025 kg m^2 (4.2.1.5) that is 0.096 1/s, a damping ratio of
#   0.011 of the hanging swing.
# The controllers are designed from the frictionless model, as in the thesis.
name: friction
description: >-
  Regulation from psi = vartheta = 1.72 deg (4.2.1.5) with assumed viscous friction (6.2):
  ball screws 10 % above the identified damping of (3.37)/(3.38), b = 0.1 / tau; pivot
  0.0024 N m s/rad per axis (Quanser IP01/IP02 single pendulum)
stop_time: 20.0
step: 0.001            # master communication step [s] (4.2.1.5: sampling time 1 ms)
output_interval: 0.01  # recording interval [s]
seed: 1
plant:
  initial: {psi_deg: 1.72, vartheta_deg: 1.72}   # 4.2.1.5
  b_x: 1.4             # 0.1 / tau_x [1/s], tau_x = 0.0714 s (3.37)
  b_y: 2.5             # 0.1 / tau_y [1/s], tau_y = 0.04 s (3.38)
  b_psi: 0.0024        # [N m s/rad]
  b_vartheta: 0.0024   # [N m s/rad]
camera:
  period: 0.008   # one frame every 8 ms (6.2)
  delay: 0.008    # ~8 ms from capture to measured angles (6.2)
reference:
  kind: regulation
controller:
  name: state_feedback
