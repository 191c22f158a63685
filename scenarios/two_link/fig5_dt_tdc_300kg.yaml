name: fig5_dt_tdc_300kg
description: >
  Paper Figs. 5-6: the manipulator form of DT-TDC (eqs 10-15) on the two-link heavy arm,
  T = 0.05 s, second-order reference per joint with wn = 2.0 rad/s and zeta = 2.0 (Euler,
  eq 12), K = 0. The design model holds both links as point masses and knows nothing of the
  payload, distributed inertia, friction or Coriolis terms; only joint angles are measured.
  From the home pose (q1 = 30 deg, q2 = -60 deg) a step of +15 deg on the boom and +20 deg on
  the stick at t = 0.5 s. Payload 300 kg.
plant:
  kind: two_link_arm
  payload_mass: 300 kg
controller:
  kind: dt_tdc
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
