"""The levelling pass beyond the paper: its metrics' windows and units, the dead-zone
crossing and the servo model (unit behaviour, batch rows, the paper's law untouched), and
where the reversal's spike comes from."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate, simulate_batch
from dtdc_twin.errors import ParameterError, ScenarioError
from dtdc_twin.machines.excavator import SPEC
from dtdc_twin.machines.excavator.characteristic import SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.controllers import CylinderTDC, JoystickCascade
from dtdc_twin.machines.excavator.crossing import DeadZoneCrossing
from dtdc_twin.machines.excavator.kinematics import ExcavatorGeometry
from dtdc_twin.machines.excavator.levelling import LEVELLING_UNITS, windows
from dtdc_twin.machines.excavator.model import build_model
from dtdc_twin.machines.excavator.reversal import contributions, spike_breakdown
from dtdc_twin.machines.excavator.servo import ServoModel
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent

EXCAVATOR = SCENARIOS_DIR / "excavator"
PAPER = EXCAVATOR / "levelling_dt_tdc_0kg.yaml"
T = 0.02


def test_windows_of_the_levelling_command() -> None:
    """Out at +40 mm/s, stop, back at −40 mm/s: two plateaus (from twice the settling on),
    one reversal between them, the stroke from the first to the last non-zero command."""
    t = np.arange(0.0, 9.0, T)
    vx = np.interp(t, [0, 1, 1.5, 3.5, 4, 5, 5.5, 7.5, 8], [0, 0, .04, .04, 0, 0, -.04, -.04, 0])
    command = np.stack([vx, 0 * t, 0 * t], axis=1)
    stroke, plateau, reversal = windows(command, settle=10)
    assert t[stroke][[0, -1]] == pytest.approx([1.02, 7.98])
    assert t[plateau].min() == pytest.approx(1.5 + 0.4) and t[plateau].max() == pytest.approx(7.5)
    assert t[reversal][[0, -1]] == pytest.approx([3.52, 5.88])
    assert not (plateau & reversal).any()
    assert not windows(np.zeros((50, 3)), 10)[0].any()


def test_levelling_metrics_and_their_units() -> None:
    tr = simulate(scenario.load(PAPER))
    assert set(LEVELLING_UNITS) <= set(tr.metrics) and set(LEVELLING_UNITS) <= set(
        SPEC.metric_units)
    assert {LEVELLING_UNITS[k] for k in LEVELLING_UNITS} == {"mm", "deg", "%", "mm/s"}
    m = tr.metrics
    # the same path in other units: the peak height error over the stroke is the peak
    # levelling error (metres, whole run), since the tip stands still outside the stroke
    assert m["peak_stroke_height_error"] == pytest.approx(1e3 * m["peak_levelling_error"])
    assert m["peak_stroke_bucket_angle_drift"] == pytest.approx(
        np.degrees(m["peak_bucket_angle_drift"]))
    assert 0 < m["rms_stroke_height_error"] < m["peak_stroke_height_error"]
    assert m["peak_reversal_speed_error_ratio"] == pytest.approx(
        100 * m["peak_reversal_speed_error"] / 40.0)
    assert m["rms_plateau_speed_error"] < m["peak_plateau_speed_error"]
    hold = simulate(scenario.load(EXCAVATOR / "hold_payload.yaml"))
    assert all(np.isnan(hold.metrics[k]) for k in LEVELLING_UNITS)  # no stroke: undefined


def _crossing(**kwargs: float | bool) -> DeadZoneCrossing:
    return DeadZoneCrossing(ValveCharacteristic.load(SHIPPED), T, **{"rate": 1.0, **kwargs})


def test_a_start_from_standstill_ramps_from_inside_the_edge_until_it_moves() -> None:
    crossing = _crossing(margin=0.1)
    low, high = ValveCharacteristic.load(SHIPPED).dead_zone()[0]
    crossing.reset(1)
    ask = np.array([[2e-3, 0.0, 0.0]])
    still, law = np.zeros((1, 3)), np.zeros((1, 3))
    commands = []
    for _ in range(5):
        u, active, _ = crossing.step(still, ask, law)
        commands.append(u[0, 0])
        assert active[0].tolist() == [True, False, False]
    np.testing.assert_allclose(np.diff(commands), 1.0 * T)  # at the rate
    assert commands[0] == pytest.approx(high - 0.1 + T)      # from inside the edge
    u, active, _ = crossing.step(np.array([[1e-3, 0.0, 0.0]]), ask, law)  # it moves
    assert not active.any() and u[0, 0] == 0.0                             # the law's again
    crossing.step(still, 0 * ask, law)  # stopped
    u, active, _ = crossing.step(still, -ask, law)  # asked the other way, from +: a start
    assert active[0, 0] and u[0, 0] == pytest.approx(low + 0.1 - T)
    crossing.reset(1)
    crossing.step(still, ask, law)
    crossing.step(np.array([[1e-3, 0.0, 0.0]]), ask, law)  # it moves: the law's
    _, active, _ = crossing.step(still, 0.5 * ask, law)  # it stops as the set point dies
    assert not active.any()  # the end of a stop is no start


def test_no_crossing_while_moving_or_beyond_the_edge_and_the_law_wins_further_out() -> None:
    crossing = _crossing()
    crossing.reset(2)
    ask = np.array([[2e-3, -2e-3, 0.0], [2e-3, 0.0, 0.0]])
    moving = np.array([[3e-3, -3e-3, 0.0], [0.0, 0.0, 0.0]])
    far = np.array([[0.9, -0.9, 0.0], [0.95, 0.0, 0.0]])
    u, active, _ = crossing.step(moving, ask, far)
    assert active.tolist() == [[False, False, False], [True, False, False]]
    assert u[1, 0] == 0.95  # the law asks further out than the ramp: it is followed


def test_parking_rests_a_standing_cylinder_at_the_middle_of_its_dead_zone() -> None:
    """Nothing asked and standing: the middle of the identified dead zone, told to the
    DT-TDC as not the law's; moving, or asked, the law's or the crossing's as before."""
    zones = ValveCharacteristic.load(SHIPPED).dead_zone()
    crossing = _crossing(park=True)
    crossing.reset(2)
    law = np.array([[-0.17, -0.2, 0.21], [-0.17, -0.2, 0.21]])
    v = np.array([[0.0, 0.0, 0.0], [0.0, -3e-3, 0.0]])  # row 1: the stick still moving
    u, overridden, _ = crossing.step(v, np.zeros((2, 3)), law)
    np.testing.assert_allclose(u[0], zones.mean(axis=1))
    assert overridden.tolist() == [[True] * 3, [True, False, True]]
    assert u[1, 1] == law[1, 1]
    ask = np.array([[2e-3, 0.0, 0.0], [2e-3, 0.0, 0.0]])
    u, overridden, _ = crossing.step(np.zeros((2, 3)), ask, law)  # a start from the middle
    assert u[0, 0] == pytest.approx(zones[0, 1] - 0.1 + T) and overridden[0, 0]
    assert not _crossing().park  # off unless asked for


def test_the_servo_model_leads_its_spool_onto_the_target() -> None:
    """Unclipped, the predicted spool reaches the target at the end of the period; the
    model is the exact discretisation of ṡ = (u − s)/τ̂; the command stays in [−1, 1]."""
    servo = ServoModel(0.04, T)
    servo.reset(2)
    target = np.array([[0.3, -0.2, 0.0], [0.9, 0.0, -0.5]])
    u = servo.lead(target)
    spool = servo.advance(u)
    np.testing.assert_allclose(spool[0], target[0], atol=1e-15)
    assert u[1, 0] == 1.0 and 0.0 < spool[1, 0] < 0.9  # clipped: as near as it can
    held = servo.advance(np.full((2, 3), 0.5))
    np.testing.assert_allclose(held - 0.5, (spool - 0.5) * np.exp(-T / 0.04))
    with pytest.raises(ParameterError, match="must be positive"):
        ServoModel(0.0, T)


def test_bad_crossing_parameters_are_one_line_errors() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.crossing\.rate: must be greater "
                       r"than 0"):
        scenario.load(PAPER, ["controller.crossing={rate: 0}"])
    with pytest.raises(ScenarioError, match=r"^--set controller\.crossing=\{rate: 1, margin: "
                       r"0\.5\}: controller\.crossing\.margin: must be in \[0, the narrowest"):
        assemble(scenario.load(PAPER, ["controller.crossing={rate: 1, margin: 0.5}"]),
                 str(PAPER))


@pytest.mark.parametrize("extras", [{}, {"park": True, "servo": True}])
def test_crossing_rows_are_independent(extras: dict[str, bool]) -> None:
    characteristic = ValveCharacteristic.load(SHIPPED)
    reference = LinearReference.first_order([0.04] * 3, T, "exact")
    loop = CylinderTDC(characteristic, reference,
                       crossing=DeadZoneCrossing(characteristic, T, rate=1.0,
                                                 park=extras.get("park", False)),
                       servo=ServoModel(0.04, T) if extras.get("servo") else None)
    rng = np.random.default_rng(4)
    v = np.cumsum(rng.normal(scale=1e-3, size=(40, 6, 3)), axis=0)
    v[:, :, 1] *= rng.random((40, 6)) > 0.5  # standing now and then
    sp = rng.normal(scale=3e-3, size=(40, 6, 3))
    sp[:, :, 2] *= rng.random((40, 6)) > 0.3  # nothing asked now and then
    sp[10:, 3] = np.nan
    u = assert_rows_independent(loop, v, sp)
    assert np.all(np.isfinite(u[:, [0, 1, 2, 4, 5]]))
    assert np.all(np.abs(u[:, [0, 1, 2, 4, 5]]) <= 1.0)


def test_without_a_crossing_the_law_is_the_papers() -> None:
    """`crossing: null` is the default: the loop is the paper's CylinderTDC alone."""
    sim = assemble(scenario.load(PAPER))
    assert isinstance(sim.controller, JoystickCascade)
    loop = sim.controller.loop
    assert isinstance(loop, CylinderTDC) and loop.crossing is None and loop.servo is None
    series = simulate(scenario.load(PAPER, ["duration=1"])).series
    assert "controller/crossing" not in series and "controller/spool_model" not in series


def test_bad_servo_model_parameters_are_one_line_errors() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.servo_model\.time_constant: must "
                       r"be greater than 0"):
        scenario.load(PAPER, ["controller.servo_model={time_constant: 0}"])
    with pytest.raises(ScenarioError, match=r"controller\.crossing\.park: "):
        scenario.load(PAPER, ["controller.crossing={rate: 1, park: 3}"])


def test_the_reversal_spike_breaks_down_into_the_cylinders_parts() -> None:
    """The parts add up to the error (up to what the joystick layer's set points miss),
    and the paper's law leaves the boom standing while asked to move."""
    sc = scenario.load(PAPER)
    tr = simulate(sc)
    geometry = ExcavatorGeometry.from_model(build_model())
    reference = assemble(sc).reference
    parts = contributions(tr, geometry, reference)
    stroke = windows(tr["input"], 10)[0]
    residual = (tr["error"][:, :2] - parts.sum(axis=2))[stroke]
    assert np.abs(residual).max() < 0.1 * np.abs(tr["error"][stroke, :2]).max()
    breakdown = spike_breakdown(tr, geometry, reference)
    assert breakdown["error"] == pytest.approx(tr.metrics["peak_reversal_speed_error"])
    assert abs(breakdown["rest"]) < 0.2 * breakdown["error"]
    assert breakdown["boom_standing"] > 0.1


@pytest.fixture(scope="module")
def levelling() -> dict[str, list[dict[str, float]]]:
    """The paper's law, the shipped crossing and the servo model with the parked crossing,
    empty and with 0.2 kg: their metrics."""
    out = {}
    for label, stem in (("paper", "levelling_dt_tdc"), ("crossing", "levelling_dt_tdc_crossing"),
                        ("servo", "levelling_dt_tdc_servo")):
        scs = [scenario.load(EXCAVATOR / f"{stem}_{p}.yaml") for p in ("0kg", "payload")]
        out[label] = [dict(tr.metrics) for tr in simulate_batch(scs)]
    return out


def test_the_papers_law_spikes_at_the_reversal(
        levelling: dict[str, list[dict[str, float]]]) -> None:
    """More than half the commanded speed empty, more than all of it with 0.2 kg."""
    empty, payload = levelling["paper"]
    assert empty["peak_reversal_speed_error_ratio"] > 50.0
    assert payload["peak_reversal_speed_error_ratio"] > 90.0


def test_the_crossing_lowers_the_reversal_spike_and_the_height_error(
        levelling: dict[str, list[dict[str, float]]]) -> None:
    """Reversal spike and height error below 0.85× the paper's law's (measured 0.66 and
    0.52–0.72×), the plateaus' RMS error within 3 % for both."""
    for paper, crossing in zip(levelling["paper"], levelling["crossing"], strict=True):
        assert crossing["peak_reversal_speed_error_ratio"] < 0.85 * paper[
            "peak_reversal_speed_error_ratio"]
        assert crossing["peak_stroke_height_error"] < 0.85 * paper["peak_stroke_height_error"]
        assert max(paper["rms_plateau_speed_error"], crossing["rms_plateau_speed_error"]) < 3.0


def test_the_servo_model_lowers_the_spike_further_and_keeps_the_plateaus(
        levelling: dict[str, list[dict[str, float]]]) -> None:
    """Reversal spike below 0.75× the crossing's (measured 0.63 and 0.67×), yet above the
    25 % aimed for (measured 35.7 and 39.9 %); the plateaus' peak and RMS error lower than
    the crossing's, the RMS within 3 %; the height error below the paper's law's."""
    for paper, crossing, servo in zip(*(levelling[k] for k in ("paper", "crossing", "servo")),
                                      strict=True):
        assert servo["peak_reversal_speed_error_ratio"] < 0.75 * crossing[
            "peak_reversal_speed_error_ratio"]
        assert servo["peak_reversal_speed_error_ratio"] > 25.0
        for key in ("peak_plateau_speed_error", "rms_plateau_speed_error"):
            assert servo[key] < crossing[key]
        assert servo["rms_plateau_speed_error"] < 3.0
        assert servo["peak_stroke_height_error"] < 0.85 * paper["peak_stroke_height_error"]


def test_the_crossing_helps_over_hydraulic_variations() -> None:
    """Six draws of payload, pump flow and servo lag, the same for every law: the crossing's
    mean spike and worst height error are lower than the paper's law's; the servo model's
    mean spike lower than the crossing's, its plateaus' RMS error within 3 % in all."""
    rng = np.random.default_rng(2)
    draws = [[f"plant.payload_mass={rng.uniform(0, 0.2):.3f}",
              f"plant.hydraulics.pump_flow={rng.uniform(6.67e-6, 1e-5):.4e}",
              f"plant.hydraulics.servo_time_constant={rng.uniform(0.03, 0.06):.4f}"]
             for _ in range(6)]
    figures = {}
    for stem in ("levelling_dt_tdc", "levelling_dt_tdc_crossing", "levelling_dt_tdc_servo"):
        trs = simulate_batch([scenario.load(EXCAVATOR / f"{stem}_0kg.yaml", d) for d in draws])
        assert all(tr.status == "converged" for tr in trs)
        figures[stem] = np.array([[tr.metrics["peak_reversal_speed_error_ratio"],
                                   tr.metrics["peak_stroke_height_error"],
                                   tr.metrics["rms_plateau_speed_error"]] for tr in trs])
    paper, crossing, servo = (figures[f"levelling_dt_tdc{s}"] for s in ("", "_crossing",
                                                                        "_servo"))
    assert crossing[:, 0].mean() < 0.85 * paper[:, 0].mean()
    assert crossing[:, 1].max() < paper[:, 1].max()
    assert servo[:, 0].mean() < 0.8 * crossing[:, 0].mean()
    assert servo[:, 2].max() < 3.0
