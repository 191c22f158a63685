"""`dtdc-twin report`: every figure the project reproduces, regenerated, with the numbers.

Paper Figs. 1–2 (first-order plant), the stability range in T, Figs. 3–6 (two-link arm,
0/300 kg) with the payload and baseline comparison, Fig. 10 (identified valve
characteristics) and Figs. 11–12 (coordinated bucket motion), as PNGs plus `report.md`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate_batch, spec_of
from dtdc_twin.machines.excavator import build_plant
from dtdc_twin.machines.excavator.characteristic import SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.config import ExcavatorPlantConfig
from dtdc_twin.machines.excavator.identification import identify
from dtdc_twin.metrics import summarize
from dtdc_twin.output import atomic_path
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.plots import plot_characteristic, plot_runs, plot_sweep
from dtdc_twin.sweep import sweep, units_of

FO, TL, EX = (SCENARIOS_DIR / d for d in ("first_order", "two_link", "excavator"))
PAYLOADS = (0, 100, 300, 600, 1000)


class Report:
    """Collects figures and markdown while the sections run."""

    def __init__(self, out: Path, progress: Callable[[str], None]) -> None:
        self.out, self.progress = out, progress
        self.lines = ["# dtdc_twin: the paper, regenerated", ""]

    def section(self, title: str, text: str = "") -> None:
        self.progress(title)
        self.lines += [f"## {title}", "", *([text, ""] if text else [])]

    def text(self, text: str) -> None:
        self.lines += [text, ""]

    def figure(self, name: str, caption: str) -> Path:
        self.lines += [f"![{caption}]({name})", ""]
        return self.out / name

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        self.lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        self.lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
        self.lines.append("")

    def write(self) -> Path:
        path = self.out / "report.md"
        with atomic_path(path) as tmp:
            tmp.write_text("\n".join(self.lines))
        return path


def _fmt(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _runs(paths: Sequence[Path], *overrides: str) -> list[tuple[str, Any, Any, Any]]:
    """(name, trajectory, summary, scenario) of each scenario."""
    loaded = [scenario.load(path, list(overrides)) for path in paths]
    trajectories = simulate_batch(loaded, [str(p) for p in paths])
    return [(sc.name, tr, summarize(tr, sc.metrics, spec_of(sc)), sc)
            for sc, tr in zip(loaded, trajectories, strict=True)]


def _plot(report: Report, runs: list[tuple[str, Any, Any, Any]], name: str, caption: str) -> None:
    views = spec_of(runs[0][3]).views
    plot_runs([(n, tr) for n, tr, _, _ in runs], report.figure(name, caption), views)


def first_order(report: Report) -> None:
    report.section("Paper Figs. 1–2: the first-order plant ẋ = cos x + u + d(t)")
    runs = _runs([FO / "fig1_continuous_tdc.yaml", FO / "fig1_naive_tdc.yaml"])
    _plot(report, runs, "fig1_tdc.png", "Fig. 1: continuous TDC vs its naive discretization")
    runs2 = _runs([FO / "fig2_dt_tdc_T004.yaml", FO / "fig2_dt_tdc_T04.yaml"])
    _plot(report, runs2, "fig2_dt_tdc.png", "Fig. 2: DT-TDC at T = 0.04 s and 0.4 s")
    report.table(["scenario", "status", "peak error [1]", "peak error after transient [1]",
                  "final error [1]"],
                 [(n, s.status, s["peak_error_x"], s["peak_error_after_x"], s["final_error_x"])
                  for n, _, s, _ in runs + runs2])
    base = scenario.load(FO / "fig2_dt_tdc_T004.yaml", ["duration=20", "metrics.transient=5",
                                                         "metrics.final_window=2",
                                                         "metrics.max_abs_error=2"])
    periods = [0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.0, 1.25, 2.0]  # each divides 20 s
    rows = sweep(base, {"period": periods, "controller.kind": ["dt_tdc", "naive_tdc"]}, "report")
    plot_sweep(rows, "period", "peak_error_after_x", "controller.kind",
               report.figure("first_order_period_sweep.png", "stability in T"),
               "first-order plant: error after 5 s against T", units_of(base, rows))
    converged = [r["period"] for r in rows if r["controller.kind"] == "dt_tdc"
                 and r["status"] == "converged"]
    naive_ok = [r["period"] for r in rows if r["controller.kind"] == "naive_tdc"
                and not str(r["status"]).startswith("diverged")]
    report.text(f"Of the {len(periods)} periods tried ({periods[0]} … {periods[-1]} s), DT-TDC "
                f"converges at {len(converged)} (T = {', '.join(map(str, converged))} s); the "
                f"naive discretization escapes divergence at {len(naive_ok)}.")
    report.table(["T [s]", "law", "status", "peak error after 5 s [1]"],
                 [(r["period"], r["controller.kind"], r["status"],
                   r.get("peak_error_after_x", "")) for r in rows])


def two_link(report: Report) -> None:
    report.section("Paper Figs. 3–6: the two-link heavy arm, 0 and 300 kg")
    runs = _runs([TL / "fig3_dt_tdc_0kg.yaml", TL / "fig5_dt_tdc_300kg.yaml"])
    _plot(report, runs, "fig3_6_two_link.png", "Figs. 3–6: DT-TDC, 0 and 300 kg")
    base = _runs([TL / "fig5_dt_tdc_300kg.yaml", TL / "steps_pid_300kg.yaml",
                  TL / "steps_computed_torque_300kg.yaml"])
    _plot(report, base, "two_link_baselines_300kg.png", "DT-TDC and the baselines, 300 kg")
    table, peaks = [], {}
    for label, path in (("DT-TDC", "fig3_dt_tdc_0kg"), ("PID + gravity", "steps_pid_0kg"),
                        ("computed torque", "steps_computed_torque_0kg")):
        rows = sweep(scenario.load(TL / f"{path}.yaml"), {"plant.payload_mass": list(PAYLOADS)},
                     "report")
        peaks[label] = [max(r["peak_error_q1"], r["peak_error_q2"]) for r in rows]
        table += [(label, r["plant.payload_mass"],
                   *(r[f"{f}_{q}"] for f in ("peak_error", "peak_error_after", "rms_error")
                     for q in ("q1", "q2")),
                   r["control_peak_tau1"], r["control_peak_tau2"]) for r in rows]
    report.table(["controller", "payload [kg]", "peak error q1 [rad]", "q2 [rad]",
                  "peak after 3 s q1 [rad]", "q2 [rad]", "RMS error q1 [rad]", "q2 [rad]",
                  "peak torque τ1 [N·m]", "τ2 [N·m]"], table)
    ratios = ", ".join(f"{k} ×{v[2] / v[0]:.2f}" for k, v in peaks.items())
    report.text(f"Peak error at 300 kg against 0 kg (the larger of the two joints', in "
                f"rad): {ratios}.")
    arm = scenario.load(TL / "fig3_dt_tdc_0kg.yaml")
    rows = sweep(arm, {"period": [0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3],
                       "plant.payload_mass": [0, 300]}, "report")
    plot_sweep(rows, "period", "peak_error_q2", "plant.payload_mass",
               report.figure("two_link_period_sweep.png", "two-link stability in T"),
               "two-link DT-TDC: stick's peak error against T", units_of(arm, rows))
    ok = sorted({r["period"] for r in rows} - {r["period"] for r in rows
                                                if r["status"] != "converged"})
    report.text(f"Converged at both payloads for T = {', '.join(map(str, ok))} s.")
    report.table(["T [s]", "payload [kg]", "status", "peak error q1 [rad]", "q2 [rad]"],
                 [(r["period"], r["plant.payload_mass"], r["status"],
                   r.get("peak_error_q1", ""), r.get("peak_error_q2", "")) for r in rows])


def excavator(report: Report) -> None:
    report.section("Paper Fig. 10: the valve characteristics identified on the twin")
    sc = scenario.load(EX / "hold_payload.yaml", ["plant.payload_mass=0"])
    config = sc.plant
    assert isinstance(config, ExcavatorPlantConfig)
    fresh = identify(lambda n: build_plant([config] * n, sc.period, None, ["report"] * n),
                     sc.period)
    plot_characteristic(fresh, report.figure("fig10_valve_characteristic.png", "Fig. 10"),
                        "identified on the twin, empty bucket, home pose")
    shipped = ValveCharacteristic.load(SHIPPED)
    zones = fresh.dead_zone()
    report.table(["cylinder", "dead zone u", "Γ(−1) [mm/s]", "Γ(+1) [mm/s]"],
                 [(c, f"[{zones[i, 0]:+.2f}, {zones[i, 1]:+.2f}]", fresh.v_min[i] * 1e3,
                   fresh.v_max[i] * 1e3) for i, c in enumerate(("boom", "stick", "bucket"))])
    report.text(f"Largest difference from the shipped table: "
                f"{np.abs(fresh.v - shipped.v).max():.2g} m/s.")
    report.section("Paper Figs. 11–12: coordinated bucket motion")
    runs = _runs([EX / "levelling_dt_tdc_0kg.yaml", EX / "levelling_dt_tdc_payload.yaml"])
    _plot(report, runs, "fig11_12_levelling.png", "Figs. 11–12: levelling pass")
    others = _runs([EX / f"{n}.yaml" for n in ("levelling_pi_0kg", "levelling_feedforward_0kg",
                                               "digging_dt_tdc", "digging_pi", "hold_payload")])
    _plot(report, [runs[0], others[0], others[1]], "excavator_baselines.png",
          "levelling: DT-TDC, Γ⁻¹ + PI, Γ⁻¹ alone")
    keys = ("rms_error_tip_speed", "peak_error_tip_speed", "rms_error_omega",
            "peak_error_omega", "peak_levelling_error", "peak_path_error",
            "peak_bucket_angle_drift", "rms_velocity_error_boom", "rms_velocity_error_stick",
            "rms_velocity_error_bucket", "peak_loop_violation")
    report.table(["scenario", "tip speed error RMS [m/s]", "peak [m/s]",
                  "angular rate error RMS [rad/s]", "peak [rad/s]", "levelling [m]", "path [m]",
                  "bucket angle [rad]", "RMS v boom [m/s]", "stick [m/s]", "bucket [m/s]",
                  "loop violation [m]"],
                 [(n, *(s[k] for k in keys)) for n, _, s, _ in runs + others])
    rows = sweep(scenario.load(EX / "levelling_dt_tdc_0kg.yaml"),
                 {"reference.time_constant": [0.03, 0.05, 0.08, 0.1, 0.15, 0.2]}, "report")
    report.text("The desired-dynamics time constant, the DT-TDC's tuning knob:")
    report.table(["τ [s]", "status", "levelling [m]", "bucket angle [rad]"],
                 [(r["reference.time_constant"], r["status"], r["peak_levelling_error"],
                   r["peak_bucket_angle_drift"]) for r in rows])


SECTIONS = (first_order, two_link, excavator)


def generate(out: Path, progress: Callable[[str], None] = lambda _: None) -> Path:
    """Run every section into `out`; returns the markdown page."""
    report = Report(out, progress)
    for section in SECTIONS:
        section(report)
    return report.write()
