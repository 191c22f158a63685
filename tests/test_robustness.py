"""Payload robustness on any controller: the quantities are the runs' own errors with their
units, the bounds and exit codes are what `dtdc-twin robustness` promises, and this project's
own payload claims hold through it."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import robustness, scenario
from dtdc_twin.assemble import simulate
from dtdc_twin.cli import main
from dtdc_twin.errors import ScenarioError
from dtdc_twin.paths import SCENARIOS_DIR

FIG3 = SCENARIOS_DIR / "two_link" / "fig3_dt_tdc_0kg.yaml"
LEVELLING = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"


def test_the_projects_own_arm_claims_hold_through_assert_robust() -> None:
    """As tests/test_two_link_control.py: peak error < 0.08 rad from 0 to 1000 kg, 300 kg
    within 3.5× of 0 kg."""
    result = robustness.assert_robust(FIG3, {"peak_error_rad": 0.08,
                                             "peak_error_ratio@300": 3.5})
    assert result.payloads == (0.0, 100.0, 300.0, 600.0, 1000.0)
    with pytest.raises(AssertionError, match=r"peak_error_rad  0\.01 rad .* EXCEEDED"):
        robustness.assert_robust(FIG3, {"peak_error_rad": 0.01}, payloads=[0, 300])


def test_the_quantities_are_each_runs_errors() -> None:
    sc = scenario.load(FIG3)
    result = robustness.check(sc, str(FIG3), [0.0, 300.0])
    for mass, values in zip(result.payloads, result.values, strict=True):
        tr = simulate(scenario.load(FIG3, [f"plant.payload_mass={mass:g}"]))
        e = np.abs(tr["error"])
        after = e[tr.t >= 3.0 - 1e-12]
        assert values["peak_error_q1_rad"] == e[:, 0].max()
        assert values["peak_error_after_q2_rad"] == after[:, 1].max()
        assert values["rms_error_after_q1_rad"] == pytest.approx(
            np.sqrt(np.mean(after[:, 0] ** 2)), rel=1e-12)
        assert values["peak_error_rad"] == e.max()
    base, heavy = result.values
    assert heavy["peak_error_q2_ratio"] == heavy["peak_error_q2_rad"] / base["peak_error_q2_rad"]
    assert heavy["peak_error_ratio"] == max(heavy["peak_error_q1_ratio"],
                                            heavy["peak_error_q2_ratio"])
    assert result.units["peak_error_after_rad"] == "rad" and result.units[
        "peak_error_ratio"] == "1"
    assert result.shown == ("peak_error_after_q1_rad", "peak_error_after_q2_rad")


def test_the_excavator_names_carry_each_channels_unit() -> None:
    sc = scenario.load(LEVELLING, ["duration=2"])
    result = robustness.check(sc, str(LEVELLING), None, robustness.parse_bounds(
        ["peak_error_m_per_s=1", "peak_error_rad_per_s=1", "peak_path_error_m=0.1",
         "rms_velocity_error_stick_ratio@0.2=3"]))
    assert result.payloads == (0.0, 0.1, 0.2) and result.passed
    assert {k: result.units[k] for k in ("peak_error_vx_m_per_s", "peak_error_omega_rad_per_s",
                                         "peak_bucket_angle_drift_rad", "peak_path_error_m",
                                         "peak_loop_violation_ratio")} == {
        "peak_error_vx_m_per_s": "m/s", "peak_error_omega_rad_per_s": "rad/s",
        "peak_bucket_angle_drift_rad": "rad", "peak_path_error_m": "m",
        "peak_loop_violation_ratio": "1"}
    values = result.values[2]
    assert values["peak_error_m_per_s"] == max(values["peak_error_vx_m_per_s"],
                                               values["peak_error_vz_m_per_s"])
    assert result.verdicts[3].at == 0.2
    assert result.table().splitlines()[1].split("  ")[0] == "payload [kg]"


@pytest.mark.parametrize(("args", "message"), [
    (["--bound", "peak_eror=1"], "--bound peak_eror=1: unknown bound 'peak_eror' (allowed: "
     "peak_error_q1_rad, peak_error_q2_rad, peak_error_rad, "),
    (["--bound", "peak_error_rad"], "--bound peak_error_rad: expected NAME=LIMIT or "
     "NAME@PAYLOAD=LIMIT, LIMIT a number >= 0, PAYLOAD in kg"),
    (["--payloads", "100,300", "--bound", "peak_error_ratio=2"], "--bound peak_error_ratio=2: "
     "a ratio to the 0 kg run needs 0 among --payloads"),
    (["--bound", "peak_error_rad@50=1"], "--bound peak_error_rad@50=1: 50 kg is not among "
     "--payloads (0, 100, 300, 600, 1000)"),
    (["--payloads", "0,0"], "--payloads 0,0: expected distinct masses [kg] >= 0 separated by "
     "commas, e.g. 0,100,300"),
    (["--payloads", "0,9000"], "--payloads: plant.payload_mass: must be less than or equal "
     "to 5000"),
])
def test_bad_input_is_one_line_and_exit_code_2(args: list[str], message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", str(FIG3), *args]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"dtdc-twin: error: {message}")
    assert captured.err.count("\n") == 1


def test_a_machine_without_payload_is_refused() -> None:
    path = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
    with pytest.raises(ScenarioError) as error:
        robustness.check(scenario.load(path), str(path))
    assert str(error.value) == (f"{path}: plant.kind: robustness varies plant.payload_mass, "
                                "which first_order has not (allowed: two_link_arm, excavator)")


def test_exit_codes_and_a_run_that_does_not_finish(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robustness", str(FIG3), "--payloads", "0,300",
                 "--bound", "peak_error_rad=0.08"]) == 0
    assert capsys.readouterr().out.endswith("robustness: ok, 1 bounds held at 2 payloads\n")
    assert main(["robustness", str(FIG3), "--payloads", "0,300",
                 "--bound", "peak_error_ratio=2"]) == 1
    assert "robustness: FAILED, 1 of 1 bounds exceeded" in capsys.readouterr().out
    # T = 0.3 s: the DT-TDC diverges (README): no bound, and still a failure
    assert main(["robustness", str(FIG3), "--payloads", "0", "--set", "period=0.3"]) == 1
    out = capsys.readouterr().out
    assert "diverged at t = " in out and out.endswith(
        "robustness: FAILED, 1 runs did not finish\n")
