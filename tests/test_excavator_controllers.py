"""The excavator's two-stage controller on batches: eq (16) per cylinder, the valve PI
baselines and the joystick cascade, each row bit-identical to the simulation run alone."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin.machines.excavator import kinematics as kin
from dtdc_twin.machines.excavator.characteristic import RAMP, SHIPPED, ValveCharacteristic
from dtdc_twin.machines.excavator.controllers import (
    CYLINDERS,
    CylinderTDC,
    JoystickCascade,
    ValvePI,
)
from dtdc_twin.machines.excavator.joystick import JoystickLayer
from dtdc_twin.machines.excavator.model import build_model
from dtdc_twin.reference import LinearReference
from tests.controller_batch import assert_rows_independent, run_batch

GAMMA = ValveCharacteristic.load(SHIPPED)
T = 0.02
V_MAX = 0.04


@pytest.fixture(scope="module")
def geom() -> kin.ExcavatorGeometry:
    return kin.ExcavatorGeometry.from_model(build_model())


def reference() -> LinearReference:
    return LinearReference.first_order([0.04] * 3, T, "exact")


def joystick(geom: kin.ExcavatorGeometry) -> JoystickLayer:
    # sigma_0 mid-range, so that some poses of the stroke range are damped
    return JoystickLayer(geom, geom.stroke_range, V_MAX, sigma_threshold=0.07)


def test_cylinder_tdc_is_an_integrator_in_the_gamma_domain() -> None:
    """Eq (16) in the general form with F = a, G = 1 − a, K = 0:
    w(k) = w(k−1) + (1 − a)[v_sp(k) − v(k)], clipped to Γ's range, u = Γ⁻¹(w)."""
    a = float(np.exp(-T / 0.04))
    loop = CylinderTDC(GAMMA, reference())
    n = 6
    loop.reset(n)
    np.testing.assert_array_equal(loop.diagnostics["w"], np.zeros((n, 3)))
    rng = np.random.default_rng(1)
    w_prev = None
    for _ in range(10):
        v, sp = rng.uniform(-0.01, 0.01, (n, 3)), rng.uniform(-0.05, 0.05, (n, 3))
        u = loop.step(v, sp)
        w = loop.diagnostics["w"]
        if w_prev is None:
            np.testing.assert_allclose(w, a * v + (1 - a) * sp)  # δ(−1) = 0
        else:
            expected = np.clip(w_prev + (1 - a) * (sp - v), GAMMA.v_min, GAMMA.v_max)
            np.testing.assert_allclose(w, expected, atol=1e-15)
            # T·δ(k−1) = v(k) − w(k−1): the velocity Γ missed
            np.testing.assert_allclose(T * loop.diagnostics["delta_hat"], v - w_prev,
                                       atol=1e-15)
        np.testing.assert_array_equal(u, GAMMA.inverse(w))
        w_prev = w
    assert np.any(w_prev == GAMMA.v_max) or np.any(w_prev == GAMMA.v_min)  # clipped too


def test_valve_pi_integrates_conditionally() -> None:
    """u = clip(Γ⁻¹(v_sp) + k_p e + k_i I⁺); I⁺ = I + T e, frozen where u saturates in the
    direction e pushes."""
    kp, ki = np.array([5.0, 10.0, 20.0]), 50.0
    pi = ValvePI(GAMMA, kp, ki, T)
    pi.reset(2)
    sp = np.array([[0.01, -0.01, 0.0], [0.03, -0.03, 0.03]])
    integral = np.zeros((2, 3))
    for k in range(30):
        v = np.full((2, 3), 0.002 * np.sin(k))
        u = pi.step(v, sp)
        e = sp - v
        raw = GAMMA.inverse(sp) + kp * e + ki * (integral + T * e)
        np.testing.assert_allclose(u, np.clip(raw, -1.0, 1.0), atol=1e-15)
        winding = (np.abs(raw) > 1.0) & (np.sign(raw) == np.sign(e))
        integral = np.where(winding, integral, integral + T * e)
    assert np.any(np.abs(u) == 1.0) and np.any(np.abs(u) < 1.0)
    feedforward = ValvePI(GAMMA, 0.0, 0.0, T)
    feedforward.reset(2)
    np.testing.assert_array_equal(feedforward.step(v, sp), np.clip(GAMMA.inverse(sp), -1, 1))
    none = ValvePI(None, 1.0, 0.0, T)
    none.reset(2)
    np.testing.assert_array_equal(none.step(v, sp), sp - v)


def test_cascade_differences_the_strokes_and_feeds_the_loop(geom: kin.ExcavatorGeometry) -> None:
    layer = joystick(geom)
    cascade = JoystickCascade(layer, CylinderTDC(GAMMA, reference()), T)
    assert cascade.channels == {"setpoint": CYLINDERS, "velocity": CYLINDERS,
                                "joystick_status": ("flags",), "delta_hat": CYLINDERS,
                                "w": CYLINDERS}
    n = 3
    cascade.reset(n)
    assert {k: v.shape for k, v in cascade.diagnostics.items()} == {
        "setpoint": (n, 3), "velocity": (n, 3), "joystick_status": (n, 1),
        "delta_hat": (n, 3), "w": (n, 3)}
    s0 = np.tile(kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, [0.3, -2.0, -1.2])),
                 (n, 1))
    r = np.array([[0.01, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.1]])
    loop = CylinderTDC(GAMMA, reference())
    loop.reset(n)
    s_prev = s0
    for k in range(3):
        s = s0 + 1e-4 * k * np.arange(1, n + 1)[:, None]
        u = cascade.step(s, r)
        d = cascade.diagnostics
        setpoint, status = layer.step(s, r)
        np.testing.assert_array_equal(d["setpoint"], setpoint)
        np.testing.assert_array_equal(d["joystick_status"], status[:, None].astype(float))
        v = (s - s_prev) / T  # zero at the first sample
        np.testing.assert_array_equal(d["velocity"], v)
        np.testing.assert_array_equal(u, loop.step(v, setpoint))
        np.testing.assert_array_equal(d["w"], loop.diagnostics["w"])
        s_prev = s
    assert d["joystick_status"][1, 0] == 2.0  # the second row is speed-scaled


def batch_inputs(geom: kin.ExcavatorGeometry, steps: int = 25
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Stroke samples y (steps, 8, 3) and joystick commands r (steps, 8, 3): a slow pass,
    a run into the boom's upper stroke end, a speed-scaled command, a damped pose, a stop
    through the valves' dead zones, sensor noise, and rows going NaN and inf mid-run."""
    rng = np.random.default_rng(3)
    t = np.arange(steps)[:, None] * T
    poses = np.array([[0.3, -2.0, -1.2], [0.25, -1.65, -0.6], [0.3, -2.0, -1.2],
                      [-0.2, -1.1, -0.5], [0.3, -2.0, -1.2], [0.1, -1.8, -0.9],
                      [0.25, -1.65, -0.6], [0.3, -2.0, -1.2]])
    s0 = kin.lengths_to_strokes(geom, kin.cylinder_lengths(geom, poses))
    s0[1, 0] = geom.stroke_range[0, 1] - 0.004
    y = np.repeat(s0[None], steps, axis=0)
    r = np.zeros_like(y)
    r[:, 0] = [0.01, 0.0, 0.0]
    y[:, 0] += t * [0.005, -0.003, 0.002]
    r[:, 1] = [0.0, 0.01, 0.0]
    y[:, 1, 0] += np.minimum(t[:, 0] * 0.01, 0.004)  # reaches the end and stays
    r[:, 2] = [0.3, -0.2, 0.5]
    y[:, 2] += t * [0.02, -0.02, 0.03]
    r[:, 3] = [0.01, 0.0, 0.0]
    r[:, 4] = np.where(t < 0.2, 0.01, 0.0) * [1.0, 0.0, 0.0]  # stops: w through the ramp
    y[:, 4] += np.minimum(t, 0.2) * [0.002, -0.001, 0.001] + RAMP * 0.1 * np.sin(40 * t)
    r[:, 5] = rng.uniform(-0.02, 0.02, (steps, 3))
    y[:, 5] += rng.normal(0.0, 2e-4, (steps, 3))
    r[:, 6] = [0.0, 0.0, 0.05]
    y[10:, 6, 1] = np.nan  # a sensor fails
    r[:, 7] = [0.01, 0.0, 0.0]
    r[12:, 7, 0] = np.inf
    return y, r


@pytest.mark.parametrize("loop", ["dt_tdc", "pi", "feedforward", "pi_no_feedforward"])
def test_cascade_rows_are_bit_identical_alone_and_in_a_batch(
    geom: kin.ExcavatorGeometry, loop: str
) -> None:
    loops = {
        "dt_tdc": lambda: CylinderTDC(GAMMA, reference()),
        "pi": lambda: ValvePI(GAMMA, [20.0, 30.0, 40.0], 200.0, T),
        "feedforward": lambda: ValvePI(GAMMA, 0.0, 0.0, T),
        "pi_no_feedforward": lambda: ValvePI(None, 20.0, 200.0, T),
    }
    cascade = JoystickCascade(joystick(geom), loops[loop](), T)
    y, r = batch_inputs(geom)
    u = assert_rows_independent(cascade, y, r)
    _, diagnostics = run_batch(cascade, y, r)
    flags = diagnostics["joystick_status"][1:, :, 0].astype(np.int64)
    for row, flag in ((1, 4), (2, 2), (3, 1)):  # stroke end, scaled, damped
        assert np.any(flags[:, row] & flag), (row, flag)
    assert np.all(np.isfinite(u[:, :6])) and np.all(np.abs(u[:, :6]) <= 1.0)
    if loop != "feedforward":
        assert np.any(np.abs(u[:, :6]) == 1.0)  # some valve saturates
    assert np.all(np.isnan(u[11:, 6]))  # NaN from the second NaN sample on
    if loop == "dt_tdc":
        w = diagnostics["w"][1:]
        assert np.any(np.abs(w[:, :6]) < RAMP) and np.any(np.abs(w[:, :6]) >= RAMP)


@pytest.mark.parametrize("loop", ["dt_tdc", "pi"])
def test_velocity_loops_rows_are_bit_identical_alone_and_in_a_batch(loop: str) -> None:
    controller = (CylinderTDC(GAMMA, reference()) if loop == "dt_tdc"
                  else ValvePI(GAMMA, [20.0, 30.0, 40.0], 200.0, T))
    rng = np.random.default_rng(4)
    v = rng.uniform(-0.03, 0.03, (30, 6, 3))
    sp = rng.uniform(-0.06, 0.06, (30, 6, 3))
    sp[:, 1] *= 0.01  # around the dead zone
    v[5:, 2, 0] = np.nan
    sp[7:, 3, 1] = np.inf
    v[9:, 4] = -np.inf
    assert_rows_independent(controller, v, sp)
