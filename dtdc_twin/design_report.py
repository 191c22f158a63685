"""The report's sections beyond the paper, against the paper's own law: the designed error
feedback K and the start-up on the two-link arm; the excavator's levelling pass, where its
reversal's spike comes from and the dead-zone crossing (sections of `dtdc-twin report`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate_batch, spec_of
from dtdc_twin.config import UniformUncertainty
from dtdc_twin.machines.excavator.kinematics import ExcavatorGeometry
from dtdc_twin.machines.excavator.model import build_model
from dtdc_twin.machines.excavator.names import HINGES
from dtdc_twin.machines.excavator.reversal import spike_breakdown
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.plots import plot_heatmap, plot_runs
from dtdc_twin.sweep import sweep

if TYPE_CHECKING:
    from dtdc_twin.report import Report

TL, EX = SCENARIOS_DIR / "two_link", SCENARIOS_DIR / "excavator"
PAYLOADS = (0, 100, 300, 600, 1000)
#: The hold of the held starts [s]: four times the 1.9 s of K = 0's slow error pole.
HOLD = "start={hold: 8.0}"
#: The arm's variants: label, scenario, overrides.
ARM_VARIANTS = (
    ("K = 0 (paper), released", "fig3_dt_tdc_0kg", ()),
    ("K = 0 (paper), held 8 s", "fig3_dt_tdc_0kg", (HOLD,)),
    ("designed, 7 rad/s, released", "designed_dt_tdc_0kg", ()),
    ("designed, 7 rad/s, held 8 s", "designed_dt_tdc_0kg", (HOLD,)),
    ("designed + payload estimate, released", "estimated_payload_dt_tdc_0kg", ()),
    ("designed + payload estimate, held 8 s", "estimated_payload_dt_tdc_0kg", (HOLD,)),
)
BANDWIDTHS = (3.0, 5.0, 7.0, 9.0)
NOISE = (0.0, 1e-4, 3e-4, 1e-3)
QUANTIZATION = (1e-4, 1e-3)


def _sweep(name: str, overrides: Sequence[str], grid: dict[str, list[Any]]
           ) -> list[dict[str, Any]]:
    return sweep(scenario.load(TL / f"{name}.yaml", list(overrides)), grid, "report")


def after(row: Mapping[str, Any]) -> float:
    """The larger joint's peak |q − q_d| after the transient [rad] (both joints in rad)."""
    return max(float(row["peak_error_after_q1"]), float(row["peak_error_after_q2"]))


def peak_torque(row: Mapping[str, Any]) -> float:
    """The larger joint's peak torque [N·m]."""
    return max(float(row["control_peak_tau1"]), float(row["control_peak_tau2"]))


def two_link_design(report: Report) -> None:
    """Payload robustness of K = 0, the designed K and the designed K with the payload
    estimate, released or held; then the same under sensor noise and quantization, over
    the design bandwidth."""
    report.section("Beyond the paper: the error feedback K designed, and the start-up",
                   "The two-link arm's steps (T = 0.05 s) with K = 0 (the paper) and with K "
                   "placing every error pole at exp(−ωT), and with the payload estimated "
                   "into the design model as well, released at t = 0 or held at rest "
                   "by the controller for 8 s first; error = peak |q − q_d| after t = 3 s.")
    runs = [scenario.load(TL / f"{name}.yaml") for name in (
        "fig5_dt_tdc_300kg", "designed_dt_tdc_300kg", "estimated_payload_dt_tdc_300kg")]
    plot_runs(list(zip(("K = 0 (paper), 300 kg", "designed K, 7 rad/s, 300 kg",
                        "designed K + payload estimate, 300 kg"),
                       simulate_batch(runs), strict=True)),
              report.figure("two_link_designed_k_300kg.png", "K = 0 and the designed K"),
              spec_of(runs[0]).views)
    table = []
    for label, name, overrides in ARM_VARIANTS:
        rows = _sweep(name, overrides, {"plant.payload_mass": list(PAYLOADS)})
        zero = after(rows[0])
        table += [(label, r["plant.payload_mass"], r["status"], after(r), after(r) / zero,
                   peak_torque(r)) for r in rows]
    report.table(["variant", "payload [kg]", "status", "error after 3 s [rad], larger joint",
                  "ratio to 0 kg", "peak torque [N·m], larger joint"], table)
    report.text("Under sensor noise (σ [rad]) and quantization (step [rad]): error after "
                "3 s [mrad] at 0 kg / 300 kg, for K = 0 and the design bandwidth ω [rad/s]:")
    sensors = [("sensors.noise_std", v) for v in NOISE] + [
        ("sensors.quantization", v) for v in QUANTIZATION]
    cells: dict[tuple[str, float], list[str]] = {s: [] for s in sensors}
    heat = []
    for key, values in (("sensors.noise_std", NOISE), ("sensors.quantization", QUANTIZATION)):
        grid: dict[str, list[Any]] = {key: list(values), "plant.payload_mass": [0, 300]}
        paper = _sweep("fig3_dt_tdc_0kg", (), grid)
        designed = _sweep("designed_dt_tdc_0kg", (), {"controller.error_bandwidth":
                                                       list(BANDWIDTHS), **grid})
        estimated = _sweep("estimated_payload_dt_tdc_0kg", (), grid)
        for value in values:
            for rows in [paper] + [[r for r in designed
                                    if r["controller.error_bandwidth"] == w]
                                   for w in BANDWIDTHS] + [estimated]:
                pair = [r for r in rows if r[key] == value]
                cells[(key, value)].append(" / ".join(_mrad(r) for r in pair))
        if key == "sensors.noise_std":
            heat = [r for r in designed if r["plant.payload_mass"] == 0]
    report.table(["sensors", "K = 0", *(f"ω = {w:g}" for w in BANDWIDTHS),
                  "ω = 7 + payload estimate"],
                 [(f"{key.split('.')[1]} {value:g}", *cells[(key, value)])
                  for key, value in sensors])
    plot_heatmap([{**r, "error_after": after(r)} for r in heat], "controller.error_bandwidth",
                 "sensors.noise_std", "error_after",
                 report.figure("two_link_design_noise.png", "error against ω and noise"),
                 "two-link, 0 kg: error after 3 s [rad] against ω and the sensor noise")


def _mrad(row: dict[str, Any]) -> str:
    if str(row["status"]).startswith(("diverged", "error")):
        return str(row["status"])
    value = f"{1e3 * after(row):.2f}"
    return value if row["status"] == "converged" else f"{value} ({row['status']})"


#: The levelling variants: label, scenario stem (``_0kg`` / ``_payload`` appended), overrides.
LEVELLING_VARIANTS = (
    ("paper's law (K = 0, no extras)", "levelling_dt_tdc", ()),
    ("paper's law, held 1 s", "levelling_dt_tdc", ("start={hold: 1.0}",)),
    ("paper's law, ideal servo (truth changed)", "levelling_dt_tdc",
     ("plant.hydraulics.servo_time_constant=0.001", "plant.hydraulics.servo_rate_limit=1e4")),
    ("dead-zone crossing, 1 /s", "levelling_dt_tdc_crossing", ()),
    ("dead-zone crossing, 1 /s, K: pole 0.5", "levelling_dt_tdc_crossing",
     ("controller.error_poles=[0.5]",)),
    ("servo model + parked crossing", "levelling_dt_tdc_servo", ()),
    ("servo model + parked crossing, K: pole 0.4", "levelling_dt_tdc_servo",
     ("controller.error_poles=[0.4]",)),
)
LEVELLING_FIGURES = ("peak_reversal_speed_error_ratio", "peak_reversal_speed_error",
                     "peak_plateau_speed_error", "rms_plateau_speed_error",
                     "peak_stroke_height_error", "rms_stroke_height_error",
                     "peak_stroke_bucket_angle_drift")
#: The hydraulic variations of the robustness check: key, low, high.
VARIATIONS = (("plant.payload_mass", 0.0, 0.2), ("plant.hydraulics.pump_flow", 6.67e-6, 1e-5),
              ("plant.hydraulics.servo_time_constant", 0.03, 0.06))


def excavator_levelling(report: Report) -> None:
    """The levelling pass: the paper's law against the dead-zone crossing and the servo
    model, empty and with 0.2 kg; where the reversal's spike comes from; the same over
    hydraulic variations."""
    report.section("Beyond the paper: the levelling pass's reversal through the dead zone",
                   "Bucket-speed error |(V_x, V_z) − (V_x, V_z)_d| at the reversal and on the "
                   "plateaus [% of the 40 mm/s commanded], cutting-edge height error over the "
                   "stroke [mm], bucket angle drift [deg] (`levelling.py`).")
    table, runs = [], {}
    for label, stem, overrides in LEVELLING_VARIANTS:
        scs = [scenario.load(EX / f"{stem}_{p}.yaml", list(overrides)) for p in ("0kg", "payload")]
        for payload, sc, tr in zip(("0", "0.2"), scs, simulate_batch(scs), strict=True):
            runs[(label, payload)] = (sc, tr)
            table.append((label, payload, tr.status, *(tr.metrics[k] for k in LEVELLING_FIGURES)))
    report.table(["variant", "payload [kg]", "status", "reversal [%]", "reversal [mm/s]",
                  "plateau peak [%]", "plateau RMS [%]", "height peak [mm]", "height RMS [mm]",
                  "bucket drift [deg]"], table)
    plot_runs([(f"{label}, 0.2 kg", runs[(label, "0.2")][1]) for label in
               (LEVELLING_VARIANTS[0][0], LEVELLING_VARIANTS[3][0], LEVELLING_VARIANTS[5][0])],
              report.figure("levelling_crossing.png",
                            "the paper's law, the crossing and the servo model"),
              spec_of(runs[(LEVELLING_VARIANTS[0][0], "0")][0]).views)
    report.text("Where the spike comes from: at its peak, each cylinder's part of the error "
                "along it [mm/s] (`reversal.py`), and how long each stood while asked to move "
                "during the reversal [s]:")
    geometry = ExcavatorGeometry.from_model(build_model())
    rows = []
    for label in (LEVELLING_VARIANTS[0][0], LEVELLING_VARIANTS[3][0], LEVELLING_VARIANTS[5][0]):
        for payload in ("0", "0.2"):
            sc, tr = runs[(label, payload)]
            b = spike_breakdown(tr, geometry, assemble(sc).reference)
            rows.append((label, payload, b["time"], b["error"], *(b[c] for c in HINGES),
                         b["rest"], *(b[f"{c}_standing"] for c in HINGES)))
    report.table(["variant", "payload [kg]", "at [s]", "error [mm/s]", "boom", "stick",
                  "bucket", "rest", "boom stood [s]", "stick stood [s]", "bucket stood [s]"],
                 rows)
    uncertain = [UniformUncertainty(key=k, kind="uniform", low=lo, high=hi)
                 for k, lo, hi in VARIATIONS]
    report.text("Over 16 draws of payload (0–0.2 kg), pump flow (±20 %) and servo time "
                "constant (30–60 ms), seed 0, the mean and the worst:")
    rows = []
    for label, stem in ((LEVELLING_VARIANTS[0][0], "levelling_dt_tdc"),
                        (LEVELLING_VARIANTS[3][0], "levelling_dt_tdc_crossing"),
                        (LEVELLING_VARIANTS[5][0], "levelling_dt_tdc_servo")):
        done = sweep(scenario.load(EX / f"{stem}_0kg.yaml"), {}, "report", samples=16,
                     uncertain=uncertain)
        values = {k: [float(r[k]) for r in done] for k in
                  ("peak_reversal_speed_error_ratio", "peak_stroke_height_error",
                   "rms_plateau_speed_error")}
        rows.append((label, sum(r["status"] == "converged" for r in done),
                     *(f(v) for v in values.values() for f in (_mean, max))))
    report.table(["variant", "converged of 16", "reversal mean [%]", "reversal worst [%]",
                  "height mean [mm]", "height worst [mm]", "plateau RMS mean [%]",
                  "plateau RMS worst [%]"], rows)


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values))
