name: steps_computed_torque_300kg
description: >
  Baseline for paper Figs. 3-6: computed torque with the same point-mass design model
  (D, G) and no estimate of what it leaves out (payload, distributed inertia, friction,
  Coriolis); error dynamics kp = 100 1/s^2, kd = 20 1/s (w = 10 rad/s, critically damped;
  the best of a 3x3 grid on the 0 kg case, see the README).
  Same plant, sensors and steps. Payload 300 kg.
plant:
  kind: two_link_arm
  payload_mass: 300.0
controller:
  kind: computed_torque
  kp: 100.0
  kd: 20.0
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
