# regulation.yaml with a first-order low-pass (AngleFilter.fmu, T = 4 ms) between the
# camera and the controller: the controller acts on the filtered angles.  The system
# section adds the instance and its connections; the two connections into the filter's
# outputs' targets (controller.psi, controller.vartheta) replace the loop's
# camera -> controller ones.  Effect on the regulation metrics: docs/systems.md.
name: filtered_camera
description: Regulation (4.2.1.5) with a low-pass filter on the camera's angles
stop_time: 20.0
step: 0.001
output_interval: 0.01
seed: 1
plant:
  initial: {psi_deg: 1.72, vartheta_deg: 1.72}
camera:
  period: 0.008
  delay: 0.008
reference:
  kind: regulation
controller:
  name: state_feedback
system:
  instances:
    filter: {fmu: AngleFilter, start: {T: 0.004}}
  connections:
    - {source: camera.psi, target: filter.psi_measured}
    - {source: camera.vartheta, target: filter.vartheta_measured}
    - {source: filter.psi, target: controller.psi}
    - {source: filter.vartheta, target: controller.vartheta}
