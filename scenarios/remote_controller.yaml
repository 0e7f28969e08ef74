# circle_ramp (4.2.2.5) for 60 s with the controller outside the process (thesis 6.2): the
# RemoteController bridge in the controller's place sends every step's inputs to a remote
# controller and applies its voltages.  Start the remote first:
#   python -m pendulum3d.remote robust_tracking --port 50070
# As written the run is in lockstep: every reply is awaited (up to 1 s), and the results
# equal those of circle_ramp's robust_tracking in the process to the last bit.  Paced by
# the wall clock (`cosim run remote_controller --realtime`), give the replies a deadline
# inside the 1 ms step instead (deadline: 0.0005): a later one holds the last voltages and
# counts as a miss.  docs/realtime.md.
name: remote_controller
description: circle_ramp with robust_tracking served by a remote controller over UDP (6.2)
stop_time: 60.0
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
  name: robust_tracking   # the law the remote serves: labels the run and its metrics
  remote:
    host: 127.0.0.1       # this computer (the default); another host must be named
    port: 50070
    deadline: 1.0         # s: lockstep, every reply awaited
    lost_after: 5         # misses in a row: then stop_reason remote_lost
