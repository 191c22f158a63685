"""The excavator twin under the two-stage controller (paper §5, Figs. 10–12): the
identified characteristic, the per-cylinder DT-TDC of eq (16), coordinated motion."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.excavator import build_plant
from dtdc_twin.machines.excavator.characteristic import (
    RAMP,
    SHIPPED,
    STANDSTILL,
    ValveCharacteristic,
)
from dtdc_twin.machines.excavator.config import ExcavatorPlantConfig
from dtdc_twin.machines.excavator.controllers import CylinderTDC, JoystickCascade
from dtdc_twin.machines.excavator.identification import identify
from dtdc_twin.paths import SCENARIOS_DIR
from tests.helpers import run_file

EXCAVATOR = SCENARIOS_DIR / "excavator"
GAMMA = ValveCharacteristic.load(SHIPPED)


def extras(name: str, *overrides: str) -> dict[str, float]:
    _, tr = run_file(EXCAVATOR / f"{name}.yaml", *overrides)
    assert tr.status == "converged"
    return dict(tr.metrics)


def test_shipped_characteristic_is_what_identify_measures() -> None:
    """`dtdc-twin identify` on the shipped twin (empty bucket, home pose) regenerates the
    table the controllers use: the design model is a measurement, not the truth model."""
    sc = scenario.load(EXCAVATOR / "hold_payload.yaml", ["plant.payload_mass=0"])
    assert isinstance(sc.plant, ExcavatorPlantConfig)
    config = sc.plant
    fresh = identify(lambda n: build_plant([config] * n, sc.period, None, ["test"] * n),
                     sc.period)
    np.testing.assert_allclose(fresh.u, GAMMA.u)
    np.testing.assert_allclose(fresh.v, GAMMA.v, atol=1e-8)


def test_characteristic_has_dead_zones_and_an_inverse_across_them() -> None:
    zones = GAMMA.dead_zone()
    assert np.all(zones[:, 0] < 0) and np.all(zones[:, 1] > 0)
    assert np.all(GAMMA.v_min < -0.03) and np.all(GAMMA.v_max > 0.03)
    target = np.repeat([[0.004], [0.02], [-0.004], [-0.03]], 3, axis=1)
    np.testing.assert_allclose(GAMMA(GAMMA.inverse(target)), target, atol=1e-9)
    np.testing.assert_array_equal(GAMMA.inverse(np.zeros((1, 3))), np.zeros((1, 3)))
    small = GAMMA.inverse(np.full((1, 3), RAMP / 2))
    np.testing.assert_allclose(small[0], zones[:, 1] / 2)  # ramps to the edge, no flip-flop
    np.testing.assert_allclose(GAMMA.inverse(np.full((1, 3), -RAMP / 2))[0], zones[:, 0] / 2)
    np.testing.assert_array_equal(GAMMA.inverse(np.array([[1.0, -1.0, np.inf]])), [[1, -1, 1]])


def test_characteristic_rows_are_bit_identical_alone_and_in_a_batch() -> None:
    """Γ and Γ⁻¹ on every branch (retract, ramp either side of 0, extend, the table's knots,
    beyond its range, NaN) per row: the same bits in a batch as alone."""
    zones = GAMMA.dead_zone()
    w = np.array([
        [0.01, -0.02, 0.03],  # both branches
        [RAMP, -RAMP, 0.0],  # branch edges, zero
        [np.nextafter(RAMP, 0), -np.nextafter(RAMP, 0), -0.0],  # just on the ramp
        [RAMP / 3, -RAMP / 7, 1e-12],
        [1.0, -1.0, np.inf],  # beyond the table: saturated
        GAMMA.v[5], GAMMA.v[-5],  # on the knots
        [np.nan, 0.01, -np.inf],
        [STANDSTILL, -STANDSTILL, 2 * STANDSTILL],
    ])
    u = np.vstack([GAMMA.inverse(w), zones.T, [[np.nan, 2.0, -2.0]]])
    for f, x in ((GAMMA.inverse, w), (GAMMA, u)):
        batch = f(x)
        assert batch.shape == x.shape
        for i in range(len(x)):
            assert np.array_equal(f(x[i : i + 1])[0], batch[i], equal_nan=True), (f, i)
        flipped = f(x[::-1])
        assert np.array_equal(flipped, batch[::-1], equal_nan=True)


def test_hold_with_payload_the_bucket_does_not_move() -> None:
    m = extras("hold_payload")
    assert m["peak_path_error"] < 5e-4  # [m] over 10 s, 0.2 kg in the bucket
    assert m["peak_bucket_angle_drift"] < 2e-3


@pytest.mark.parametrize("name", ["levelling_dt_tdc_0kg", "levelling_dt_tdc_payload"])
def test_levelling_pass_keeps_the_bucket_level(name: str) -> None:
    """A horizontal stroke of 80 mm out and back: the tip stays within 8 mm of the commanded
    line, the bucket within 0.02 rad of its angle, the loops closed to 0.1 mm."""
    m = extras(name)
    assert m["peak_levelling_error"] < 0.008
    assert m["peak_path_error"] < 0.012
    assert m["peak_bucket_angle_drift"] < 0.02
    assert m["peak_loop_violation"] < 1e-4
    for cylinder in ("boom", "stick", "bucket"):
        assert m[f"rms_velocity_error_{cylinder}"] < 0.0012  # [m/s]


def test_dt_tdc_beats_the_feedforward_and_pi_baselines() -> None:
    dt = extras("levelling_dt_tdc_0kg")
    ff = extras("levelling_feedforward_0kg")
    pi = extras("levelling_pi_0kg")
    assert dt["peak_path_error"] < ff["peak_path_error"] / 5
    assert dt["peak_bucket_angle_drift"] < ff["peak_bucket_angle_drift"] / 10
    assert dt["peak_path_error"] < pi["peak_path_error"]
    assert dt["peak_bucket_angle_drift"] < pi["peak_bucket_angle_drift"]


def test_digging_force_is_rejected() -> None:
    dt, pi = extras("digging_dt_tdc"), extras("digging_pi")
    assert dt["peak_path_error"] < 0.008
    assert dt["peak_path_error"] < pi["peak_path_error"]
    _, without = run_file(EXCAVATOR / "digging_dt_tdc.yaml", "plant.tip_force=null")
    assert without.metrics["peak_path_error"] < dt["peak_path_error"]  # the force did act


def test_controller_is_the_two_stage_cascade_on_strokes_only() -> None:
    sc = scenario.load(EXCAVATOR / "levelling_dt_tdc_0kg.yaml")
    parts = assemble(sc, "test")
    assert isinstance(parts.controller, JoystickCascade)
    assert isinstance(parts.controller.loop, CylinderTDC)
    assert parts.plant.sensor_names == ("s_boom", "s_stick", "s_bucket")


@pytest.mark.parametrize(("override", "message"), [
    ("plant.hydraulics={pump_flw: 1e-5}", r"plant\.hydraulics\.pump_flw: unknown key in "
     r"plant\.hydraulics \(allowed: bore, bypass_area"),
    ("plant.hydraulics={pump_flow: -1}", r"plant\.hydraulics\.pump_flow: -1 m³/s is outside "
     r"the plausible range 1e-08 … 0\.01 m³/s"),
    ("plant.hydraulics={bore: 8 mm, rod: 8 mm}", r"plant\.hydraulics: rod \(0\.008 m\) must be "
     r"thinner than the bore \(0\.008 m\)"),
    ("plant.hydraulic_substeps=3", r"--set plant\.hydraulic_substeps=3: "
     r"plant\.hydraulic_substeps: 3 updates per period must divide the 20 physics steps of "
     r"a period"),
    ("controller.characteristic=nowhere.csv", r"controller\.characteristic: nowhere\.csv: "
     r"cannot read file \(No such file or directory\)"),
    ("reference.time_constant=[0.04, 0.04, 0.1]", r"--set reference\.time_constant=\[0\.04, "
     r"0\.04, 0\.1\]: reference\.time_constant: the excavator's bucket and cylinder velocity "
     r"dynamics share one time constant \(allowed: a scalar\)"),
    ("plant.q0=[0, 0, 0]", r"--set plant\.q0=\[0, 0, 0\]: plant\.q0: q=\[0\. 0\. 0\.\]: "
     r"stick_cyl_slide stroke -0\.00584 m outside \[0\.0, 0\.08\] m"),
])
def test_bad_excavator_input(override: str, message: str) -> None:
    """Refused by `check`: when loading (hydraulics keys, units and ranges) or building."""
    with pytest.raises(ScenarioError, match=message):
        assemble(scenario.load(EXCAVATOR / "levelling_dt_tdc_0kg.yaml", [override]),
                 "levelling.yaml")


def test_controllers_of_other_machines_are_refused() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.kind: unknown kind 'pid' "
                       r"\(allowed: dt_tdc, valve_pi\)"):
        scenario.load(EXCAVATOR / "levelling_dt_tdc_0kg.yaml", ["controller={kind: pid, kp: 1}"])


def test_joystick_section_is_refused_elsewhere() -> None:
    path = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
    with pytest.raises(ScenarioError, match=r"joystick: unknown key \(allowed: name, "):
        scenario.load(path, ["joystick={max_cylinder_speed: 0.02}"])
