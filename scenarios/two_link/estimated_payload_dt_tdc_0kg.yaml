name: estimated_payload_dt_tdc_0kg
description: >
  The paper's steps on the two-link heavy arm with the designed error feedback of
  designed_dt_tdc (every error pole at 0.705, 7 rad/s) and the payload estimated into the
  design model, an extra beyond the paper: a point mass at the stick tip fitted to the torque
  the model misses (B⁺δ) with a 0.5 s time constant, so that the one-sample-old δ̂ no longer
  lags the payload's pose-dependent gravity. The README's control-design tables compare it
  with K = 0 and the designed K alone. Payload 0 kg.
plant:
  kind: two_link_arm
  payload_mass: 0.0
controller:
  kind: dt_tdc
  error_bandwidth: 7.0
  payload_estimate: {time_constant: 0.5}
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
