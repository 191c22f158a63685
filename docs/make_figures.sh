#!/usr/bin/env bash
# Regenerates every figure of the README from the shipped scenarios with the CLI.
# Usage: bash docs/make_figures.sh   (from the repository root, venv in .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
cli=.venv/bin/dtdc-twin
out=docs/figures
fo=scenarios/first_order

$cli compare $fo/fig1_continuous_tdc.yaml $fo/fig1_naive_tdc.yaml --png $out/fig1_tdc.png
$cli compare $fo/fig2_dt_tdc_T004.yaml $fo/fig2_dt_tdc_T04.yaml --png $out/fig2_dt_tdc.png
$cli sweep $fo/fig2_dt_tdc_T004.yaml \
  --grid period=0.01,0.02,0.05,0.1,0.2,0.4,0.7,1.0,1.5,2.0 \
  --grid controller.kind=dt_tdc,naive_tdc \
  --set duration=20 --set metrics.transient=5 --set metrics.max_abs_error=2 \
  --csv $out/first_order_period_sweep.csv --png $out/first_order_period_sweep.png

tl=scenarios/two_link
$cli compare $tl/fig3_dt_tdc_0kg.yaml $tl/fig5_dt_tdc_300kg.yaml --png $out/fig3_6_two_link.png
$cli compare $tl/fig5_dt_tdc_300kg.yaml $tl/steps_pid_300kg.yaml \
  $tl/steps_computed_torque_300kg.yaml --png $out/two_link_baselines_300kg.png
$cli compare $tl/pickup_300kg_dt_tdc.yaml --png $out/two_link_pickup.png
for s in fig3_dt_tdc_0kg steps_pid_0kg steps_computed_torque_0kg; do
  $cli sweep $tl/$s.yaml --grid plant.payload_mass=0,100,300,600,1000 \
    --csv $out/payload_sweep_$s.csv
done
$cli sweep $tl/fig3_dt_tdc_0kg.yaml --grid period=0.002,0.005,0.01,0.02,0.05,0.1,0.15,0.2,0.3 \
  --grid plant.payload_mass=0,300 --metric peak_error \
  --csv $out/two_link_period_sweep.csv --png $out/two_link_period_sweep.png

ex=scenarios/excavator
$cli identify $ex/hold_payload.yaml --set plant.payload_mass=0 \
  --out models/excavator/valve_characteristic.csv --png $out/fig10_valve_characteristic.png
$cli compare $ex/levelling_dt_tdc_0kg.yaml $ex/levelling_dt_tdc_payload.yaml \
  --png $out/fig11_12_levelling.png
$cli compare $ex/levelling_dt_tdc_0kg.yaml $ex/levelling_pi_0kg.yaml \
  $ex/levelling_feedforward_0kg.yaml --png $out/excavator_baselines.png
$cli compare $ex/digging_dt_tdc.yaml $ex/digging_pi.yaml --png $out/excavator_digging.png
$cli compare $ex/hold_payload.yaml --png $out/excavator_hold.png
$cli sweep $ex/levelling_dt_tdc_0kg.yaml --grid reference.time_constant=0.03,0.05,0.08,0.1,0.15,0.2 \
  --csv $out/excavator_tau_sweep.csv
