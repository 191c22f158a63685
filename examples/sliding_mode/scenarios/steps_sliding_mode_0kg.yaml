name: steps_sliding_mode_0kg
description: >
  The two-link heavy arm's joint steps (as scenarios/two_link/fig3_dt_tdc_0kg.yaml) under
  the example sliding-mode law of this package: lambda = 3 1/s, eta = 20 rad/s^2,
  phi = 1 rad/s (the best of a few tries over 0 to 1000 kg). Payload 0 kg.
plant:
  kind: two_link_arm
  payload_mass: 0.0
controller:
  kind: sliding_mode
  lam: 3.0
  eta: 20.0
  phi: 1.0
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
