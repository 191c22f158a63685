"""Calibration of the excavator's hydraulic truth model on logs of a 'machine': the twin with
hidden parameters (pump flow ±30 %, each dead zone ±0.1, servo time constant ×0.5 and ×2)
running the shipped excitation experiments open loop.

- Noise-free logs: every parameter recovered within 0.5 %.
- Logs of a real stroke sensor (`NOISE`: a potentiometer read by a 12-bit ADC over 100 mm:
  quantization 0.025 mm, white noise σ 0.02 mm): within 5 %, the true value inside the
  reported 95 % interval.
- On a different experiment (``prbs``) than the one fitted (``steps``): the hold-out RMS
  residual at least 10× below the uncalibrated twin's.
- A parameter the experiment does not excite is flagged and keeps its value.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dtdc_twin import scenario
from dtdc_twin.calibration import excitation, fit, logs
from dtdc_twin.calibration.replay import machine_for
from dtdc_twin.cli import main
from dtdc_twin.machines.excavator.config import ExcavatorScenario
from dtdc_twin.paths import SCENARIOS_DIR
from tests.helpers import assert_recovered_within_intervals

BASE = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"
KEYS = ["plant.hydraulics.pump_flow,plant.hydraulics.dead_zone,"
        "plant.hydraulics.servo_time_constant"]
NOISE = ["sensors.noise_std=2e-5", "sensors.quantization=2.5e-5"]
#: The base scenario's values (`HydraulicParams`' defaults).
NOMINAL = {"plant.hydraulics.pump_flow": 0.5e-3 / 60, "plant.hydraulics.dead_zone.boom": 0.2,
           "plant.hydraulics.dead_zone.stick": 0.15, "plant.hydraulics.dead_zone.bucket": 0.25,
           "plant.hydraulics.servo_time_constant": 0.04}
#: Hidden truths of two machines: the first noise-free, the second behind `NOISE`.
SLOW = {"plant.hydraulics.pump_flow": 0.7 * 0.5e-3 / 60, "plant.hydraulics.dead_zone.boom": 0.10,
        "plant.hydraulics.dead_zone.stick": 0.25, "plant.hydraulics.dead_zone.bucket": 0.30,
        "plant.hydraulics.servo_time_constant": 0.02}
FAST = {"plant.hydraulics.pump_flow": 1.3 * 0.5e-3 / 60, "plant.hydraulics.dead_zone.boom": 0.28,
        "plant.hydraulics.dead_zone.stick": 0.07, "plant.hydraulics.dead_zone.bucket": 0.35,
        "plant.hydraulics.servo_time_constant": 0.08}


def overrides(truth: dict[str, float]) -> list[str]:
    zones = [truth[f"plant.hydraulics.dead_zone.{c}"] for c in ("boom", "stick", "bucket")]
    return [f"plant.hydraulics.pump_flow={truth['plant.hydraulics.pump_flow']!r}",
            f"plant.hydraulics.dead_zone={zones}",
            f"plant.hydraulics.servo_time_constant={truth['plant.hydraulics.servo_time_constant']}"]


@pytest.fixture(scope="module")
def base() -> ExcavatorScenario:
    sc = scenario.load(BASE)
    assert isinstance(sc, ExcavatorScenario)
    return sc


@pytest.fixture(scope="module")
def experiments(base: ExcavatorScenario) -> dict[str, excitation.Experiment]:
    """The shipped designs, short: steps (3 levels, 0.3 s) and 4 s of prbs."""
    return {"steps": excitation.design(base, str(BASE), "steps", [0.0], levels=3, hold=0.3),
            "prbs": excitation.design(base, str(BASE), "prbs", [0.0], duration=4.0, seed=1)}


def machine_log(base: ExcavatorScenario, experiment: excitation.Experiment,
                truth: dict[str, float], extra: list[str], name: str) -> logs.MachineLog:
    machine = scenario.with_overrides(base, [*overrides(truth), *extra], "machine")
    assert isinstance(machine, ExcavatorScenario)
    _, trajectory, _ = excitation.play(machine, "machine", experiment.runs[0],
                                       experiment.period)
    schema = machine_for(base, str(BASE)).schema(base)
    return excitation.as_log(trajectory, schema, 0.0, name)


def test_the_experiments_stay_inside_the_strokes_and_say_what_they_excite(
        base: ExcavatorScenario, experiments: dict[str, excitation.Experiment],
        tmp_path: Path) -> None:
    for kind, experiment in experiments.items():
        log = machine_log(base, experiment, FAST, [], kind)
        assert np.all(log.y > 0.002) and np.all(log.y < np.array([0.088, 0.078, 0.068]))
        assert np.all(np.abs(log.u) <= 1.0)
        for key in FAST:
            assert key not in experiment.not_excited and experiment.sensitivity[key] > 0
        path = tmp_path / f"{kind}.yaml"
        experiment.save(path, str(BASE))
        assert excitation.Experiment.load(path).runs == experiment.runs
    for experiment in experiments.values():  # one valve at a time: no relief
        assert "below the relief pressure" in experiment.not_excited[
            "plant.hydraulics.relief_pressure"]
    steps = experiments["steps"].runs[0].holds
    for valve in range(3):  # each valve held at ±1/3, ±2/3, ±1 with the others closed
        levels = {h[1 + valve] for h in steps if h[0] == 0.3 and h[1 + valve] != 0.0
                  and sum(u != 0 for u in h[1:]) == 1}
        assert {abs(u) for u in levels} == {0.3333, 0.6667, 1.0}


def test_noise_free_logs_recover_every_parameter_and_the_hold_out_drops(
        base: ExcavatorScenario, experiments: dict[str, excitation.Experiment],
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Through the command line: the steps log fitted, the prbs log held out."""
    schema = machine_for(base, str(BASE)).schema(base)
    paths = []
    for kind in ("steps", "prbs"):
        path = tmp_path / f"{kind}.csv"
        logs.write(path, machine_log(base, experiments[kind], SLOW, [], str(path)), schema)
        paths.append(str(path))
    out = tmp_path / "calibrated.yaml"
    assert main(["calibrate", str(BASE), paths[0], "--holdout", paths[1], "--fit", *KEYS,
                 "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    fitted = {p["parameter"]: p["fitted"] for p in result["parameters"]}
    for key, true in SLOW.items():
        assert fitted[key] == pytest.approx(true, rel=5e-3), key
    holdout = result["holdout"]
    assert holdout["total_rms_after_mm"] * 10 <= holdout["total_rms_before_mm"]
    calibrated = scenario.load(out)
    assert calibrated.plant.hydraulics["dead_zone"] == pytest.approx(
        [fitted[f"plant.hydraulics.dead_zone.{c}"] for c in ("boom", "stick", "bucket")])
    assert Path(result["report"]).stat().st_size > 10_000
    assert yaml.safe_load(out.read_text())["name"] == "levelling_dt_tdc_0kg_calibrated"


def test_noisy_logs_within_5_percent_inside_the_95_percent_interval(
        base: ExcavatorScenario, experiments: dict[str, excitation.Experiment]) -> None:
    fit_log = machine_log(base, experiments["steps"], FAST, [*NOISE, "seed=2"], "steps")
    holdout = machine_log(base, experiments["prbs"], FAST, [*NOISE, "seed=3"], "prbs")
    machine = machine_for(base, str(BASE))
    result = fit.calibrate(machine, base, str(BASE), [fit_log], [holdout], KEYS)
    assert_recovered_within_intervals(result, FAST)
    assert result.fit.total_after == pytest.approx(0.022, rel=0.3)  # the sensor's noise [mm]


def test_what_the_experiment_does_not_excite_is_flagged_not_fitted(
        base: ExcavatorScenario, experiments: dict[str, excitation.Experiment]) -> None:
    """The boom's part of the steps experiment: neither the relief pressure (no stroke end
    held) nor the bucket's dead zone (its valve stays closed) can be determined."""
    holds = experiments["steps"].runs[0].holds
    boom_only = tuple(h for h in holds if h[2] == 0.0 and h[3] == 0.0)
    experiment = excitation.Experiment("steps", 0.02, (excitation.Run(0.0, boom_only[:8]),),
                                       {}, {})
    truth = {**NOMINAL, "plant.hydraulics.pump_flow": FAST["plant.hydraulics.pump_flow"]}
    log = machine_log(base, experiment, truth, [], "boom")
    machine = machine_for(base, str(BASE))
    result = fit.calibrate(machine, base, str(BASE), [log], [], [
        "plant.hydraulics.pump_flow,plant.hydraulics.relief_pressure,"
        "plant.hydraulics.dead_zone.bucket"])
    by_label = {e.parameter.label: e for e in result.estimates}
    for label in ("plant.hydraulics.relief_pressure", "plant.hydraulics.dead_zone.bucket"):
        assert by_label[label].fitted is None and by_label[label].interval is None
        assert by_label[label].note.startswith("not excited")
    assert by_label["plant.hydraulics.pump_flow"].fitted == pytest.approx(
        FAST["plant.hydraulics.pump_flow"], rel=5e-3)
    assert set(result.fitted) == {"plant.hydraulics.pump_flow"}


def test_identify_from_a_steps_log_matches_the_twins_characteristic(
        base: ExcavatorScenario, tmp_path: Path) -> None:
    """Γ from a log of the steps experiment on the base twin against the paper's Fig. 10
    procedure run on the twin at the same commands (same settle and window): within 2 % of
    the fastest speed (the log holds each level at another pose)."""
    from dtdc_twin.machines.excavator import build_plant
    from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic
    from dtdc_twin.machines.excavator.identification import identify

    experiment = excitation.design(base, str(BASE), "steps", [0.0], levels=4, hold=0.4)
    path = tmp_path / "steps.csv"
    schema = machine_for(base, str(BASE)).schema(base)
    logs.write(path, machine_log(base, experiment, NOMINAL, [], str(path)), schema)
    out = tmp_path / "gamma.csv"
    assert main(["identify", str(BASE), "--log", str(path),
                 "--out", str(out)]) == 0
    from_log = ValveCharacteristic.load(out)
    grid = np.linspace(-1, 1, 9)  # the levels, and the recentring commands held long enough
    assert set(grid) <= set(from_log.u) <= set(grid) | {-0.8, 0.8}
    on_twin = identify(lambda n: build_plant([base.plant] * n, base.period, None,
                                             [str(BASE)] * n), base.period, 9)
    at_levels = from_log(np.repeat(grid[:, None], 3, axis=1))
    scale = np.abs(on_twin.v).max(axis=0)
    assert np.all(np.abs(at_levels - on_twin.v) <= 0.02 * scale)


def test_excite_designs_runs_and_logs_through_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Design on the base twin, run it on a 'machine' (--set), log it as a `.rrd`; the log
    holds the experiment's commands. An arm scenario is refused: it has no valves."""
    design, rrd = tmp_path / "steps.yaml", tmp_path / "machine.rrd"
    assert main(["excite", str(BASE), "--out", str(design), "--levels", "2", "--hold", "0.2"]) \
        == 0
    assert "plant.hydraulics.relief_pressure: predicted σ" in capsys.readouterr().out
    assert main(["excite", str(BASE), "--experiment", str(design), "--log", str(rrd),
                 *[a for o in overrides(FAST) for a in ("--set", o)]]) == 0
    experiment = excitation.Experiment.load(design)
    sc = scenario.load(BASE)
    log = logs.read(rrd, machine_for(sc, str(BASE)).schema(sc))
    np.testing.assert_array_equal(log.u, experiment.runs[0].commands(experiment.period))
    assert log.payload == 0.0 and log.pressure is not None
    arm = SCENARIOS_DIR / "two_link" / "calibration_pid.yaml"
    assert main(["excite", str(arm), "--out", str(tmp_path / "arm.yaml")]) == 2
    assert "excite designs valve experiments for the excavator" in capsys.readouterr().err
