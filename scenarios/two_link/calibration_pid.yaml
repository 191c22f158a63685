name: calibration_pid
description: >
  Excitation experiment for calibrating the arm's twin (dtdc-twin calibrate): the joint PID
  of steps_pid_0kg.yaml tracks sines about the home pose on both joints at different
  frequencies (boom 0.15 rad at 0.25 Hz, stick 0.2 rad at 0.4 Hz), so that the joints
  reverse (Coulomb friction), move at varying speeds (viscous damping) and carry the payload
  through changing lever arms. Log its torques and joint angles (the .rrd of `dtdc-twin run`
  is such a log).
plant:
  kind: two_link_arm
  payload_mass: 0.0
controller:
  kind: pid
  kp: [1.6e+6, 1.0e+5]
  ki: [1.0e+6, 6.0e+4]
  kd: [6.4e+5, 4.0e+4]
  gravity_feedforward: true
reference:
  kind: second_order
  natural_frequency: 6.0
  damping: 1.0
  discretization: euler
inputs:
  q1: {kind: sine, amplitude: 0.15, frequency: 0.25, offset: 0.5235987755982988}
  q2: {kind: sine, amplitude: 0.2, frequency: 0.4, offset: -1.0471975511965976}
period: 0.05
duration: 8.0
metrics:
  transient: 1.0
  tolerance: 0.05
  final_window: 1.0
  max_abs_error: 1.0
