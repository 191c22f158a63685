name: fig1_naive_tdc
description: >
  Paper Fig. 1, the naive discretization of the continuous TDC with sampling period
  T = L = 0.05 s and the delayed derivative by a backward difference,
  u(k) = u(k-1) - [x(k-1) - x(k-2)]/L - x(k) + r(k). Same plant, disturbance and
  reference as fig1_continuous_tdc; it diverges in a growing oscillation.
plant:
  kind: first_order
  x0: 0.0
  disturbance: {kind: step, time: 0.5, final: 0.5}
controller:
  kind: naive_tdc
reference:
  kind: first_order
  time_constant: 1.0
  discretization: exact
inputs:
  x: {kind: step, time: 0.0, final: 1.0}
period: 0.05
duration: 15.0
metrics:
  transient: 1.5
  tolerance: 0.01
  final_window: 1.0
  max_abs_error: 1.0
