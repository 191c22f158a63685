name: designed_dt_tdc_0kg
description: >
  The paper's steps on the two-link heavy arm (as fig3/fig5_dt_tdc) with the error feedback
  K designed rather than zero: every error pole of each joint at z = exp(-7 T) = 0.705
  (a continuous bandwidth of 7 rad/s, against the reference's slow 0.54 rad/s pole that
  K = 0 leaves the error), placed on the loop with velocities from differences, K inside
  range(B). The README's control-design tables compare it with K = 0. Payload 0 kg.
plant:
  kind: two_link_arm
  payload_mass: 0.0
controller:
  kind: dt_tdc
  error_bandwidth: 7.0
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
