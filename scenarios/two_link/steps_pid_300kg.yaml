name: steps_pid_300kg
description: >
  Baseline for paper Figs. 3-6: a discrete PID per joint on the same plant, sensors
  (joint angles only) and steps, following the same reference-model trajectory, with
  gravity feed-forward from the same point-mass design model. Tuned on the 0 kg case (see
  the README: kp = J w^2, kd = 2 J w, ki = kp w / 4 with J the design model's diagonal
  inertia at home and w = 5 rad/s, then the best of a 3x2x2 grid on the 0 kg case). Payload
  300 kg.
plant:
  kind: two_link_arm
  payload_mass: 300.0
controller:
  kind: pid
  kp: [1.6e+6, 1.0e+5]
  ki: [1.0e+6, 6.0e+4]
  kd: [6.4e+5, 4.0e+4]
  gravity_feedforward: true
reference:
  kind: second_order
  natural_frequency: 2.0
  damping: 2.0
  discretization: euler
inputs:
  q1: {kind: step, time: 0.5, initial: 0.5235987755982988, final: 0.7853981633974483}
  q2: {kind: step, time: 0.5, initial: -1.0471975511965976, final: -0.6981317007977318}
period: 0.05
duration: 12.0
metrics:
  transient: 3.0
  tolerance: 0.01
  final_window: 1.0
  max_abs_error: 1.0
