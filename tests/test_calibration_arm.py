"""Calibration of the two-link arm's joint damping, Coulomb friction and payload on logs of a
'machine': the twin with hidden values (×0.5 … ×2 of the model's damping and friction, an
unknown payload) run in closed loop by the shipped excitation scenario, its torques and
joint angles logged.

- Noise-free logs: every parameter recovered within 0.5 %.
- Logs of real joint encoders (`NOISE`: 17-bit absolute encoders, quantization
  2π/2¹⁷ = 4.8e-5 rad, white noise σ 2e-5 rad): within 5 %, the true value inside the
  reported 95 % interval.
- On a different experiment (joint steps under the same PID) than the one fitted: the
  hold-out RMS residual at least 10× below the uncalibrated twin's.
- A `.rrd` of ``dtdc-twin run`` is a log too.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate
from dtdc_twin.calibration import excitation, fit, logs
from dtdc_twin.calibration.replay import machine_for
from dtdc_twin.cli import main
from dtdc_twin.errors import ScenarioError
from dtdc_twin.paths import SCENARIOS_DIR
from tests.helpers import assert_recovered_within_intervals

EXPERIMENT = SCENARIOS_DIR / "two_link" / "calibration_pid.yaml"
STEPS = SCENARIOS_DIR / "two_link" / "steps_pid_0kg.yaml"
KEYS = ["plant.joint_damping,plant.joint_friction,plant.payload_mass"]
NOISE = ["sensors.noise_std=2e-5", "sensors.quantization=4.79e-5"]
#: Hidden truths (the model: damping 1e4, 4e3 N·m·s/rad; friction 2e3, 1e3 N·m; 0 kg).
HEAVY = {"plant.joint_damping.boom": 1.8e4, "plant.joint_damping.stick": 2.4e3,
         "plant.joint_friction.boom": 3.5e3, "plant.joint_friction.stick": 600.0,
         "plant.payload_mass": 350.0}
WORN = {"plant.joint_damping.boom": 5e3, "plant.joint_damping.stick": 8e3,
        "plant.joint_friction.boom": 4e3, "plant.joint_friction.stick": 500.0,
        "plant.payload_mass": 800.0}


def overrides(truth: dict[str, float]) -> list[str]:
    return [f"plant.joint_damping=[{truth['plant.joint_damping.boom']}, "
            f"{truth['plant.joint_damping.stick']}]",
            f"plant.joint_friction=[{truth['plant.joint_friction.boom']}, "
            f"{truth['plant.joint_friction.stick']}]",
            f"plant.payload_mass={truth['plant.payload_mass']}"]


def machine_log(path: Path, truth: dict[str, float], extra: list[str],
                name: str) -> logs.MachineLog:
    """The closed-loop run of `path` on the machine, logged without its payload."""
    sc = scenario.load(path, [*overrides(truth), *extra])
    trajectory = simulate(sc, str(path))
    schema = machine_for(sc, str(path)).schema(sc)
    return excitation.as_log(trajectory, schema, None, name)


@pytest.fixture(scope="module")
def base() -> scenario.Scenario:
    return scenario.load(EXPERIMENT, ["duration=5"])


def test_noise_free_logs_recover_every_parameter_and_the_hold_out_drops(
        base: scenario.Scenario) -> None:
    log = machine_log(EXPERIMENT, HEAVY, ["duration=5"], "sines")
    holdout = machine_log(STEPS, HEAVY, ["duration=4"], "steps")
    machine = machine_for(base, str(EXPERIMENT))
    result = fit.calibrate(machine, base, str(EXPERIMENT), [log], [holdout], KEYS)
    for estimate in result.estimates:
        assert estimate.fitted == pytest.approx(HEAVY[estimate.parameter.label], rel=5e-3)
    assert result.holdout is not None
    assert result.holdout.total_after * 10 <= result.holdout.total_before
    assert result.output_unit == "mrad"


def test_noisy_logs_within_5_percent_inside_the_95_percent_interval(
        base: scenario.Scenario) -> None:
    log = machine_log(EXPERIMENT, WORN, ["duration=5", *NOISE, "seed=1"], "sines")
    holdout = machine_log(STEPS, WORN, ["duration=4", *NOISE, "seed=2"], "steps")
    machine = machine_for(base, str(EXPERIMENT))
    result = fit.calibrate(machine, base, str(EXPERIMENT), [log], [holdout], KEYS)
    assert_recovered_within_intervals(result, WORN)


def test_a_recording_of_the_twin_is_a_log(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """`dtdc-twin run … --out X.rrd` on the machine, then `calibrate` on the `.rrd` (its
    payload is the recorded scenario's, so it is not fitted)."""
    rrd = tmp_path / "machine.rrd"
    assert main(["run", str(EXPERIMENT), "--set", "duration=4", "--out", str(rrd),
                 *[a for o in overrides(HEAVY) for a in ("--set", o)]]) == 0
    out = tmp_path / "arm.yaml"
    capsys.readouterr()
    assert main(["calibrate", str(EXPERIMENT), str(rrd), "--set", "plant.payload_mass=350",
                 "--fit", "plant.joint_damping,plant.joint_friction", "--out", str(out),
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for p in result["parameters"]:
        assert p["fitted"] == pytest.approx(HEAVY[p["parameter"]], rel=5e-3)
    calibrated = scenario.load(out)
    assert calibrated.plant.joint_friction == pytest.approx(
        (HEAVY["plant.joint_friction.boom"], HEAVY["plant.joint_friction.stick"]), rel=5e-3)
    with pytest.raises(ScenarioError, match=r"plant\.payload_mass: every log gives its payload"):
        fit.calibrate(machine_for(calibrated, str(out)), calibrated, str(out),
                      [logs.read(rrd, machine_for(calibrated, str(out)).schema(calibrated))],
                      [], ["plant.payload_mass"])
