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
