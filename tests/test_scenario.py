"""Scenario validation: each kind of bad input gets its one-line message."""

from __future__ import annotations

from pathlib import Path

import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.errors import ScenarioError
from dtdc_twin.paths import SCENARIOS_DIR
from tests.helpers import FIRST_ORDER

BASE = FIRST_ORDER / "fig2_dt_tdc_T004.yaml"
SHIPPED = sorted(SCENARIOS_DIR.rglob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_and_assembles(path: Path) -> None:
    sc = scenario.load(path)
    assert sc.name == path.stem
    assemble(sc, str(path))


@pytest.mark.parametrize(("override", "expected"), [
    ("controller.gian=1",
     "--set controller.gian=1: controller.gian: unknown key in controller "
     "(allowed: gain, error_poles, error_bandwidth, kind)"),
    ("colour=red", "--set colour=red: colour: unknown key (allowed: name, description, "
     "plant, controller, reference, inputs, period, duration, sensors, metrics, "
     "uncertainty, seed, start)"),
    ("controller.kind=lqr", "--set controller.kind=lqr: controller.kind: unknown kind "
     "'lqr' (allowed: dt_tdc, continuous_tdc, naive_tdc)"),
    ("period=fast", "--set period=fast: period: 'fast': unknown unit 'fast': expected a time "
     "as a number in s or with a unit (e.g. '20 ms')"),
    ("period=-0.1", "--set period=-0.1: period: must be greater than 0"),
    ("duration=0.01", "--set duration=0.01: duration: must be at least one period (0.04 s)"),
    ("reference.time_constant=[1, 0]",
     "--set reference.time_constant=[1, 0]: reference.time_constant: must be positive and "
     "finite, got (1.0, 0.0)"),
    ("plant.disturbance.kind=pulse", "--set plant.disturbance.kind=pulse: "
     "plant.disturbance.kind: unknown kind 'pulse' (allowed: constant, step, ramp, "
     "piecewise, sine)"),
    ("inputs.x={kind: ramp, start: 2, end: 1, final: 1}",
     "--set inputs.x={kind: ramp, start: 2, end: 1, final: 1}: inputs.x: end (1.0) must be "
     "after start (2.0)"),
    ("sensors.noise_std=-1", "--set sensors.noise_std=-1: sensors.noise_std: must be greater "
     "than or equal to 0"),
    ("metrics.final_window=100", "--set metrics.final_window=100: metrics.final_window: "
     "must not exceed duration (8.0 s)"),
    ("plant.kind=four_link", "--set plant.kind=four_link: plant.kind: unknown kind "
     "'four_link' (allowed: first_order, two_link_arm, excavator)"),
])
def test_bad_values_name_file_key_and_what_is_allowed(override: str, expected: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario.load(BASE, [override])
    assert str(info.value) == expected
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("override", "message"), [
    ("plant.x0=.nan", r"plant\.x0: must be a finite number"),
    ("inputs.x={kind: constant, value: .inf}", r"inputs\.x\.value: must be a finite number"),
    ("period=1e-9", r"duration: gives 8e\+09 samples of period 1e-09 s \(allowed: at most "
     r"10,000,000\)"),
])
def test_non_finite_and_oversized_values_are_refused(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        scenario.load(BASE, [override])


def test_a_combination_the_machine_cannot_run_cannot_be_written() -> None:
    """Each machine's scenario type takes only its own sections and kinds."""
    with pytest.raises(ScenarioError, match=r"joystick: unknown key \(allowed: name, "):
        scenario.load(BASE, ["joystick={max_cylinder_speed: 0.03}"])
    excavator = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"
    with pytest.raises(ScenarioError, match=r"joystick\.max_cylinder_speed: must be positive"):
        scenario.load(excavator, ["joystick={max_cylinder_speed: -1}"])
    with pytest.raises(ScenarioError, match=r"controller\.kp: unknown key in controller "
                       r"\(allowed: gain, error_poles, error_bandwidth, kind, characteristic, "
                       r"crossing, servo_model\)"):
        scenario.load(excavator, ["controller.kp=0.5"])
    with pytest.raises(ScenarioError, match=r"reference\.kind: unknown kind 'second_order' "
                       r"\(allowed: first_order\)"):
        scenario.load(excavator, ["reference={kind: second_order, natural_frequency: 1, "
                                  "damping: 1}"])


def test_errors_found_at_assembly_name_the_override() -> None:
    sc = scenario.load(BASE, ["controller.gain=[[1, 2], [3, 4]]"])
    with pytest.raises(ScenarioError, match=r"^--set controller\.gain=\[\[1, 2\], \[3, 4\]\]: "
                       r"controller\.gain: must be a scalar or a 1x1 matrix"):
        assemble(sc, str(BASE))


def test_continuous_delay_must_be_a_multiple_of_the_period() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.delay: must be an integer multiple "
                       r"\(>= 2\) of period: delay 0\.05 s, period 0\.03 s"):
        scenario.load(FIRST_ORDER / "fig1_continuous_tdc.yaml", ["period=0.03", "duration=3"])


def test_missing_key_and_yaml_syntax(tmp_path: Path) -> None:
    text = BASE.read_text()
    missing = tmp_path / "missing.yaml"
    missing.write_text(text.replace("period: 0.04\n", ""))
    with pytest.raises(ScenarioError, match=r"missing\.yaml: period: required key is missing"):
        scenario.load(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match=r"broken\.yaml: not valid YAML at line 2"):
        scenario.load(broken)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match=r"list\.yaml: must be a YAML mapping"):
        scenario.load(listing)
    with pytest.raises(ScenarioError, match=r"nope\.yaml: cannot read file"):
        scenario.load(tmp_path / "nope.yaml")


def test_impossible_combinations_found_at_assembly() -> None:
    sc = scenario.load(BASE, ["inputs={q1: {kind: step, final: 1}}"])
    with pytest.raises(ScenarioError, match=r"inputs: must name exactly the plant's "
                       r"reference channels \(allowed: x\)"):
        assemble(sc, str(BASE))
    sc = scenario.load(BASE, ["controller.gain=[[1, 0], [0, 1]]"])
    with pytest.raises(ScenarioError, match=r"controller\.gain: must be a scalar or a 1x1 "
                       r"matrix, got shape \(2, 2\)"):
        assemble(sc, str(BASE))


def test_scenarios_are_frozen_and_round_trip() -> None:
    sc = scenario.load(BASE)
    with pytest.raises(ValueError, match="frozen"):
        sc.period = 1.0  # type: ignore[misc]
    again = scenario.parse(scenario.dump(sc), "dumped")
    assert again == sc
