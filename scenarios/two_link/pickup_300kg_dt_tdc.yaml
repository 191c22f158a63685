name: pickup_300kg_dt_tdc
description: >
  The Figs. 3-6 steps with the DT-TDC, and a 300 kg payload picked up at the stick tip at
  t = 6 s, when the arm has settled: a step change in the mass the controller does not
  know. The unknown weight shows for one sample, then the delta estimate absorbs it.
plant:
  kind: two_link_arm
  payload_mass: 0.0
  payload_changes:
    - {time: 6.0, mass: 300.0}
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
