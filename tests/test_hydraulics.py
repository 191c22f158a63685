"""The hydraulic truth model against orifice physics and the servo's closed-form response."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

from dtdc_twin.errors import ModelError
from dtdc_twin.excavator.hydraulics import (
    CircuitState,
    HydraulicCircuit,
    HydraulicParams,
    ServoBank,
)

PARAMS = HydraulicParams()
CIRCUIT = HydraulicCircuit(PARAMS)
Q_P = PARAMS.pump_flow
A_P, A_A = PARAMS.piston_area, PARAMS.annulus_area
#: C_d √(2/ρ) [m²/s per m²·√Pa]: Q = ORIFICE·A·√Δp.
ORIFICE = PARAMS.discharge_coefficient * math.sqrt(2.0 / PARAMS.oil_density)


def solve(s: tuple[float, ...], force: tuple[float, ...] = (0.0, 0.0, 0.0)) -> CircuitState:
    return CIRCUIT.solve(np.array(s, dtype=float), np.array(force, dtype=float))


def residual(state: CircuitState) -> float:
    """Q_p − (Q_b + Σ Q_i + Q_r − Q_m), relative to Q_p."""
    out = (state.bypass_flow + state.metering_flow.sum() + state.relief_flow
           - state.makeup_flow)
    return abs(Q_P - out) / Q_P


def random_cases(n: int, max_force: float, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1, 1, 3), rng.uniform(-max_force, max_force, 3)) for _ in range(n)]


# --- parameters ---------------------------------------------------------------------------


def test_areas_and_override() -> None:
    assert PARAMS.piston_area == pytest.approx(math.pi * 0.008**2)
    assert PARAMS.piston_area / PARAMS.annulus_area == pytest.approx(4.0 / 3.0)
    params = dataclasses.replace(PARAMS, dead_zone=(0.1, 0.2, 0.3), pump_flow=1e-5)
    assert params.dead_zone == (0.1, 0.2, 0.3)
    assert params.pump_flow == 1e-5


@pytest.mark.parametrize(("changes", "message"), [
    ({"dead_zone": (0.1, 0.2)}, "dead_zone must be 3 values in [0, 1)"),
    ({"dead_zone": (0.1, 0.2, 1.0)}, "dead_zone must be 3 values in [0, 1)"),
    ({"pump_flow": 0.0}, "pump_flow must be positive, got 0.0"),
    ({"oil_density": math.nan}, "oil_density must be positive"),
    ({"rod": 0.016}, "rod (0.016 m) must be thinner than the bore (0.016 m)"),
])
def test_invalid_parameters_are_rejected(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ModelError, match=re.escape(message)):
        dataclasses.replace(PARAMS, **changes)


# --- servo --------------------------------------------------------------------------------


def test_servo_large_step_slews_then_lags() -> None:
    """u: 0 → 1. Slew at r until 1 − s = r·τ, at t₁ = (1 − r·τ)/r,
    then 1 − s = r·τ·e^{−(t−t₁)/τ}."""
    tau, rate = PARAMS.servo_time_constant, PARAMS.servo_rate_limit
    servo = ServoBank(PARAMS)
    dt = 1e-3
    times = dt * np.arange(1, 401)
    s = np.array([servo.advance((1.0, -1.0, 0.0), dt) for _ in times])
    t1 = (1.0 - rate * tau) / rate
    expected = np.where(times < t1, rate * times,
                        1.0 - rate * tau * np.exp(-(times - t1) / tau))
    np.testing.assert_allclose(s[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(s[:, 1], -expected, atol=1e-12)
    np.testing.assert_array_equal(s[:, 2], 0.0)
    assert np.abs(np.diff(s[:, 0], prepend=0.0)).max() <= rate * dt * (1 + 1e-12)


def test_servo_small_step_is_first_order_lag() -> None:
    """|u − s| ≤ r·τ: no slew, s = u (1 − e^{−t/τ}), exact for any dt."""
    tau = PARAMS.servo_time_constant
    servo = ServoBank(PARAMS)
    u = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(servo.advance(u, 0.05), u * (1 - math.exp(-0.05 / tau)),
                               rtol=1e-12)


def test_servo_is_exact_for_any_split_of_the_interval() -> None:
    one, many = ServoBank(PARAMS), ServoBank(PARAMS)
    u = np.array([1.0, -0.6, 0.05])
    s_one = one.advance(u, 0.1)
    for _ in range(50):
        s_many = many.advance(u, 0.002)
    np.testing.assert_allclose(s_many, s_one, atol=1e-13)


def test_servo_steady_state_clip_and_reset() -> None:
    servo = ServoBank(PARAMS)
    s = servo.advance((2.0, -0.5, 0.0), 5.0)  # u clipped to the 1.0–2.0 ms pulse range
    np.testing.assert_allclose(s, (1.0, -0.5, 0.0), atol=1e-15)
    np.testing.assert_array_equal(servo.advance((1.0, -0.5, 0.0), 0.02), s)  # holds
    servo.reset()
    np.testing.assert_array_equal(servo.position, 0.0)
    with pytest.raises(ValueError, match="dt must be non-negative"):
        servo.advance((0.0, 0.0, 0.0), -1e-3)


# --- circuit ------------------------------------------------------------------------------


@pytest.mark.parametrize("force", [(0.0, 0.0, 0.0), (300.0, -300.0, 150.0), (-250, 80, -40)])
@pytest.mark.parametrize("s", [(0.0, 0.0, 0.0), (0.2, -0.15, 0.25), (-0.19, 0.1, -0.24)])
def test_centred_spools_bypass_all_flow(s: tuple[float, ...], force: tuple[float, ...]) -> None:
    """Inside the dead zones only the centre passage is open: 3 sections A_b in series,
    A_eff = A_b/√3, P_s = (Q_p / (C_d √(2/ρ) A_eff))², whatever the load."""
    state = solve(s, force)
    np.testing.assert_array_equal(state.metering_flow, 0.0)
    np.testing.assert_array_equal(state.rod_velocity, 0.0)
    standby = (Q_P / (ORIFICE * PARAMS.bypass_area / math.sqrt(3.0))) ** 2
    assert state.supply_pressure == pytest.approx(standby, rel=1e-9)
    assert state.supply_pressure < 1e5
    assert state.bypass_flow == pytest.approx(Q_P, rel=1e-9)
    assert state.relief_flow == state.makeup_flow == 0.0


@pytest.mark.parametrize("valve", [0, 1, 2])
@pytest.mark.parametrize("load", [0.0, 30.0, 80.0])
def test_characteristic_has_the_dead_zone_and_is_monotone(valve: int, load: float) -> None:
    dead_zone = PARAMS.dead_zone[valve]
    grid = np.linspace(0.0, 1.0, 401)
    force = np.zeros(3)
    force[valve] = load  # opposes extension, aids retraction

    def velocity(s_value: float) -> float:
        s = np.zeros(3)
        s[valve] = s_value
        return float(CIRCUIT.rod_velocity_command(s, force)[valve])

    extend = np.array([velocity(x) for x in grid])
    retract = np.array([velocity(-x) for x in grid])
    assert np.all(extend[grid <= dead_zone] == 0.0)
    assert np.all(retract[grid <= dead_zone] == 0.0)
    assert np.all(np.diff(extend) >= -1e-15)
    assert np.all(np.diff(retract) <= 1e-15)
    if load == 0.0:  # flow starts right at the overlap
        assert velocity(dead_zone + 1e-3) > 0.0 > velocity(-dead_zone - 1e-3)
    else:  # an opposed load holds the check valve shut until the bypass closes enough
        assert velocity(dead_zone + 0.05) == 0.0


def test_pump_is_a_flow_source_at_full_stroke() -> None:
    """|s| = 1 shuts the centre: all of Q_p enters the cylinder, whatever the load
    pressure below P_r − (Q_p/(C_d √(2/ρ) A_m))² = 9.5 bar."""
    for pressure in (0.0, 4e5, 9e5):
        extend = solve((1.0, 0, 0), (pressure * A_P, 0, 0))
        retract = solve((-1.0, 0, 0), (-pressure * A_A, 0, 0))
        assert extend.rod_velocity[0] == pytest.approx(Q_P / A_P)
        assert retract.rod_velocity[0] == pytest.approx(-Q_P / A_A)


def test_heavier_load_extends_slower_overrunning_load_retracts_faster() -> None:
    forces = np.array([0.0, 10.0, 20.0, 40.0])
    extend = [solve((0.9, 0, 0), (f, 0, 0)).rod_velocity[0] for f in forces]
    retract_overrun = [solve((-0.9, 0, 0), (f, 0, 0)).rod_velocity[0] for f in forces]
    retract_opposed = [solve((-0.9, 0, 0), (-f, 0, 0)).rod_velocity[0] for f in forces]
    assert np.all(np.diff(extend) < 0.0)
    assert np.all(np.diff(retract_overrun) < 0.0)  # more negative: faster
    assert np.all(np.diff(retract_opposed) > 0.0)


def test_extend_retract_ratio_is_the_area_ratio_at_zero_load() -> None:
    """F = 0: opposite spools see the same orifices and Δp = P_s, so Q is the same and
    v(−s)/v(s) = −A_p/A_a exactly, at every |s| outside the dead zone."""
    for x in np.linspace(0.16, 1.0, 43):
        s = np.full(3, x)
        extend, retract = solve(tuple(s)), solve(tuple(-s))
        np.testing.assert_allclose(retract.metering_flow, extend.metering_flow, rtol=1e-12)
        moving = extend.rod_velocity > 0.0
        np.testing.assert_allclose(retract.rod_velocity[moving] / extend.rod_velocity[moving],
                                   -A_P / A_A, rtol=1e-12)


def test_a_second_valve_takes_flow_from_the_first() -> None:
    opening = np.linspace(0.0, 1.0, 41)
    first = [solve((1.0, x, 0.0)).rod_velocity[0] for x in opening]
    assert first[0] == pytest.approx(Q_P / A_P)
    assert np.all(np.diff(first) <= 0.0)
    assert first[-1] < first[0]
    both = solve((1.0, 1.0, 0.0))  # identical orifices, no load: an even split
    np.testing.assert_allclose(both.metering_flow, (Q_P / 2, Q_P / 2, 0.0), rtol=1e-9)


def test_stalled_cylinder_opens_the_relief_valve() -> None:
    stalled = solve((1.0, 0, 0), (1.1 * PARAMS.relief_pressure * A_P, 0, 0))
    assert stalled.supply_pressure == PARAMS.relief_pressure
    np.testing.assert_array_equal(stalled.rod_velocity, 0.0)  # no reverse flow either
    assert stalled.relief_flow == pytest.approx(Q_P)
    # P_L just under P_r: the orifice passes C_d √(2/ρ) A_m √(P_r − P_L), the relief the rest.
    margin = 0.1e5
    creeping = solve((1.0, 0, 0), ((PARAMS.relief_pressure - margin) * A_P, 0, 0))
    flow = ORIFICE * PARAMS.metering_area * math.sqrt(margin)
    assert creeping.supply_pressure == PARAMS.relief_pressure
    assert creeping.rod_velocity[0] == pytest.approx(flow / A_P)
    assert creeping.relief_flow == pytest.approx(Q_P - flow)


def test_flow_is_conserved_and_pressure_bounded() -> None:
    for s, force in random_cases(3000, max_force=300.0, seed=0):
        state = CIRCUIT.solve(s, force)
        assert residual(state) <= 1e-9
        assert 0.0 <= state.supply_pressure <= PARAMS.relief_pressure
        assert np.all(state.metering_flow >= 0.0)
        assert np.all(state.rod_velocity * np.sign(s) >= 0.0)
        assert state.relief_flow >= 0.0 and state.makeup_flow >= 0.0
        assert state.relief_flow == 0.0 or state.supply_pressure == PARAMS.relief_pressure
        assert state.makeup_flow == 0.0 or state.supply_pressure == 0.0


def test_supply_pressure_is_the_root_of_the_flow_balance() -> None:
    """Against a direct brentq on Q_b(P) + Σ Q_i(P) − Q_p, from the orifice equations."""
    dead_zone = np.array(PARAMS.dead_zone)
    checked = 0
    for s, force in random_cases(500, max_force=100.0, seed=1):
        x = np.clip((np.abs(s) - dead_zone) / (1 - dead_zone), 0, 1)
        p_load = np.where(s >= 0, force / A_P, -force / A_A)
        centre = (1 - x) ** PARAMS.bypass_exponent
        a_eff = 0.0 if centre.min() == 0 else PARAMS.bypass_area / math.sqrt(np.sum(centre**-2))

        def balance(p: float, x: np.ndarray = x, p_load: np.ndarray = p_load,
                    a_eff: float = a_eff) -> float:
            flow = ORIFICE * PARAMS.metering_area * x * np.sqrt(np.maximum(p - p_load, 0))
            return float(ORIFICE * a_eff * math.sqrt(p) + flow.sum() - Q_P)

        state = CIRCUIT.solve(s, force)
        if 0.0 < state.supply_pressure < PARAMS.relief_pressure:
            root = brentq(balance, 0.0, PARAMS.relief_pressure, xtol=1e-9, rtol=1e-14)
            assert state.supply_pressure == pytest.approx(root, rel=1e-7, abs=1e-3)
            checked += 1
    assert checked > 200


def test_overrunning_loads_beyond_the_pump_draw_from_tank() -> None:
    """Retracting under a large pushing force: P_B < 0 at every valve; at P_s = 0 the
    orifices pass more than Q_p and the anti-cavitation checks make up the difference."""
    force = 250.0
    state = solve((-1.0, -1.0, -1.0), (force, force, force))
    flow = ORIFICE * PARAMS.metering_area * math.sqrt(force / A_A)
    assert state.supply_pressure == 0.0
    np.testing.assert_allclose(state.metering_flow, flow, rtol=1e-12)
    assert state.makeup_flow == pytest.approx(3 * flow - Q_P)
