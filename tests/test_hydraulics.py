"""The hydraulic truth model against orifice physics and the servo's closed-form response,
on batches of simulations (a single run is a batch of one)."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator.hydraulics import (
    CircuitState,
    HydraulicCircuit,
    HydraulicParams,
    ServoBank,
)

PARAMS = HydraulicParams()
CIRCUIT = HydraulicCircuit([PARAMS])
Q_P = PARAMS.pump_flow
A_P, A_A = PARAMS.piston_area, PARAMS.annulus_area
#: C_d √(2/ρ) [m²/s per m²·√Pa]: Q = ORIFICE·A·√Δp.
ORIFICE = PARAMS.discharge_coefficient * math.sqrt(2.0 / PARAMS.oil_density)
#: One metering edge fully open: Q = METERING·x·√Δp.
METERING = ORIFICE * PARAMS.metering_area
#: Meter-out throttling κ = √(A_in³/(A_p³ + A_a³)): supply edge and return edge in series.
KAPPA_EXTEND = math.sqrt(A_P**3 / (A_P**3 + A_A**3))
KAPPA_RETRACT = math.sqrt(A_A**3 / (A_P**3 + A_A**3))


def row(state: CircuitState, i: int) -> CircuitState:
    """Simulation i of a batch solution: scalars and (3,) arrays."""
    return CircuitState(*(field[i] for field in state))


def solve(s: tuple[float, ...], force: tuple[float, ...] = (0.0, 0.0, 0.0)) -> CircuitState:
    """One simulation with the default parameters, solved as a batch of one."""
    return row(CIRCUIT.solve(np.array([s], dtype=float), np.array([force], dtype=float)), 0)


def solve_batch(s: np.ndarray, force: np.ndarray) -> CircuitState:
    """n simulations with the default parameters: s and force (n, 3)."""
    return HydraulicCircuit([PARAMS] * len(s)).solve(s, force)


def residual(state: CircuitState, pump_flow: float = Q_P) -> float:
    """Q_p − (Q_b + Σ Q_i + Q_r − Q_m), relative to Q_p, of one simulation."""
    out = (state.bypass_flow + state.metering_flow.sum() + state.relief_flow
           - state.makeup_flow)
    return float(abs(pump_flow - out) / pump_flow)


def openings(s: np.ndarray) -> np.ndarray:
    """Metering openings x = clip((|s| − d)/(1 − d), 0, 1) [-], (3,)."""
    dead_zone = np.array(PARAMS.dead_zone)
    return np.clip((np.abs(s) - dead_zone) / (1 - dead_zone), 0.0, 1.0)


def two_edge_velocity(p_supply: float, force: float, x: float,
                      extend: bool) -> tuple[float, float, float]:
    """Rod velocity v [m/s] and chamber pressures (P_in, P_out) [Pa] of one cylinder fed
    at P_s through a supply edge and drained to tank through a return edge, both of area
    A_m x, from first principles: Q_in = A_in |v| = METERING x √(P_s − P_in),
    Q_out = A_out |v| = METERING x √P_out and P_A A_p − P_B A_a = F, solved by brentq on
    P_out. A load that P_s·A_in cannot overcome is held by the check valve (v = 0)."""
    a_in, a_out, sign = (A_P, A_A, 1.0) if extend else (A_A, A_P, -1.0)
    gain = METERING * x

    def inlet_pressure(p_out: float) -> float:
        return p_supply - (a_in / a_out) ** 2 * p_out

    def force_balance(p_out: float) -> float:  # P_in A_in − P_out A_out − (±F), decreasing
        return inlet_pressure(p_out) * a_in - p_out * a_out - sign * force

    if gain == 0.0 or force_balance(0.0) <= 0.0:
        return 0.0, p_supply, 0.0
    p_out = brentq(force_balance, 0.0, (p_supply * a_in + abs(force)) / a_out,
                   xtol=1e-12, rtol=1e-14)
    return sign * gain * math.sqrt(p_out) / a_out, inlet_pressure(p_out), p_out


def random_cases(n: int, max_force: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n random spool positions and forces, (n, 3) each."""
    rng = np.random.default_rng(seed)
    cases = [(rng.uniform(-1, 1, 3), rng.uniform(-max_force, max_force, 3)) for _ in range(n)]
    return np.array([s for s, _ in cases]), np.array([f for _, f in cases])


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


def test_empty_batches_and_wrong_shapes_are_rejected() -> None:
    for component in (ServoBank, HydraulicCircuit):
        with pytest.raises(ModelError, match="needs the parameters of at least one simulation"):
            component([])
    circuit, servo = HydraulicCircuit([PARAMS] * 2), ServoBank([PARAMS] * 2)
    assert circuit.n == servo.n == 2
    with pytest.raises(ValueError, match=re.escape("must have shape (2, 3), got (3,)")):
        circuit.solve(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=re.escape("got (2, 3) and (1, 3)")):
        circuit.solve(np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=re.escape("u must have shape (2, 3), got (1, 3)")):
        servo.advance(np.zeros((1, 3)), 0.01)


# --- servo --------------------------------------------------------------------------------


def test_servo_large_step_slews_then_lags() -> None:
    """u: 0 → 1. Slew at r until 1 − s = r·τ, at t₁ = (1 − r·τ)/r,
    then 1 − s = r·τ·e^{−(t−t₁)/τ}."""
    params = [PARAMS, dataclasses.replace(PARAMS, servo_time_constant=0.01),
              dataclasses.replace(PARAMS, servo_time_constant=0.08, servo_rate_limit=5.0)]
    servo = ServoBank(params)
    dt = 1e-3
    times = dt * np.arange(1, 401)
    u = np.tile((1.0, -1.0, 0.0), (len(params), 1))
    s = np.array([servo.advance(u, dt) for _ in times])  # (time, simulation, valve)
    for i, p in enumerate(params):  # each simulation with its own τ and r
        tau, rate = p.servo_time_constant, p.servo_rate_limit
        t1 = (1.0 - rate * tau) / rate
        expected = np.where(times < t1, rate * times,
                            1.0 - rate * tau * np.exp(-(times - t1) / tau))
        np.testing.assert_allclose(s[:, i, 0], expected, atol=1e-12)
        np.testing.assert_allclose(s[:, i, 1], -expected, atol=1e-12)
        np.testing.assert_array_equal(s[:, i, 2], 0.0)
        assert np.abs(np.diff(s[:, i, 0], prepend=0.0)).max() <= rate * dt * (1 + 1e-12)


def test_servo_small_step_is_first_order_lag() -> None:
    """|u − s| ≤ r·τ: no slew, s = u (1 − e^{−t/τ}), exact for any dt."""
    tau = PARAMS.servo_time_constant
    servo = ServoBank([PARAMS])
    u = np.array([[0.3, -0.2, 0.1]])
    np.testing.assert_allclose(servo.advance(u, 0.05), u * (1 - math.exp(-0.05 / tau)),
                               rtol=1e-12)


def test_servo_is_exact_for_any_split_of_the_interval() -> None:
    one, many = ServoBank([PARAMS]), ServoBank([PARAMS])
    u = np.array([[1.0, -0.6, 0.05]])
    s_one = one.advance(u, 0.1)
    for _ in range(50):
        s_many = many.advance(u, 0.002)
    np.testing.assert_allclose(s_many, s_one, atol=1e-13)


def test_servo_steady_state_clip_and_reset() -> None:
    servo = ServoBank([PARAMS])
    s = servo.advance([(2.0, -0.5, 0.0)], 5.0)  # u clipped to the 1.0–2.0 ms pulse range
    np.testing.assert_allclose(s, [(1.0, -0.5, 0.0)], atol=1e-15)
    np.testing.assert_array_equal(servo.advance([(1.0, -0.5, 0.0)], 0.02), s)  # holds
    servo.reset()
    np.testing.assert_array_equal(servo.position, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="dt must be non-negative"):
        servo.advance([(0.0, 0.0, 0.0)], -1e-3)


def test_servo_rows_equal_each_simulation_run_alone() -> None:
    """Bit-identity: a batch of servos with their own τ and r, one row going NaN, gives
    every row exactly what that simulation gives alone, step after step."""
    rng = np.random.default_rng(3)
    params = [dataclasses.replace(PARAMS, servo_time_constant=tau, servo_rate_limit=rate)
              for tau, rate in zip(rng.uniform(0.005, 0.2, 8), rng.uniform(2.0, 30.0, 8),
                                   strict=True)]
    batch, alone = ServoBank(params), [ServoBank([p]) for p in params]
    for step in range(60):
        u = rng.uniform(-1.5, 1.5, (8, 3)) * (rng.random((8, 1)) < 0.5)
        if step == 20:
            u[3] = np.nan
        dt = float(rng.choice([0.0, 1e-3, 0.02, 0.3]))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            s = batch.advance(u, dt)
        for i in range(8):
            np.testing.assert_array_equal(s[i], alone[i].advance(u[i:i + 1], dt)[0])
    assert np.all(np.isnan(s[3])) and np.all(np.isfinite(np.delete(s, 3, axis=0)))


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

    def velocity(s_values: np.ndarray) -> np.ndarray:  # one simulation per spool position
        s, force = np.zeros((len(s_values), 3)), np.zeros((len(s_values), 3))
        s[:, valve] = s_values
        force[:, valve] = load  # opposes extension, aids retraction
        return solve_batch(s, force).rod_velocity[:, valve]

    extend, retract = velocity(grid), velocity(-grid)
    assert np.all(extend[grid <= dead_zone] == 0.0)
    assert np.all(retract[grid <= dead_zone] == 0.0)
    assert np.all(np.diff(extend) >= -1e-15)
    assert np.all(np.diff(retract) <= 1e-15)
    if load == 0.0:  # flow starts right at the overlap
        at_overlap = velocity(np.array([dead_zone + 1e-3, -dead_zone - 1e-3]))
        assert at_overlap[0] > 0.0 > at_overlap[1]
    else:  # an opposed load holds the check valve shut until the bypass closes enough
        assert velocity(np.array([dead_zone + 0.05]))[0] == 0.0


def test_pump_is_a_flow_source_at_full_stroke() -> None:
    """|s| = 1 shuts the centre: all of Q_p enters the cylinder, v = Q_p/A_in, for any
    load pressure P_L within ±Δp of [0, P_r], Δp = (Q_p/(κ C_d √(2/ρ) A_m))² the drop over
    both edges at Q_p (0.71 bar extending, 1.67 bar retracting): up to P_r − Δp = 9.29 bar
    extending, 8.33 bar retracting. Above it the relief opens and the rod slows to
    κ C_d √(2/ρ) A_m √(P_r − P_L)/A_in (below −Δp an overrunning load draws from tank)."""
    for sign, area, kappa in ((1.0, A_P, KAPPA_EXTEND), (-1.0, A_A, KAPPA_RETRACT)):
        drop = (Q_P / (kappa * METERING)) ** 2
        limit = PARAMS.relief_pressure - drop
        for pressure in (-0.999 * drop, 0.0, 0.5 * limit, 0.999 * limit):
            state = solve((sign, 0, 0), (sign * pressure * area, 0, 0))
            assert state.rod_velocity[0] == pytest.approx(sign * Q_P / area, rel=1e-9)
            assert state.supply_pressure < PARAMS.relief_pressure
            assert state.bypass_flow == state.relief_flow == state.makeup_flow == 0.0
        pressure = limit + 0.2e5
        state = solve((sign, 0, 0), (sign * pressure * area, 0, 0))
        flow = kappa * METERING * math.sqrt(PARAMS.relief_pressure - pressure)
        assert state.supply_pressure == PARAMS.relief_pressure
        assert state.rod_velocity[0] == pytest.approx(sign * flow / area, rel=1e-9)
        assert state.relief_flow == pytest.approx(Q_P - flow, rel=1e-9)
    assert 9.28e5 < PARAMS.relief_pressure - (Q_P / (KAPPA_EXTEND * METERING)) ** 2 < 9.30e5
    assert 8.32e5 < PARAMS.relief_pressure - (Q_P / (KAPPA_RETRACT * METERING)) ** 2 < 8.34e5


def test_heavier_load_extends_slower_overrunning_load_retracts_faster() -> None:
    forces = np.array([0.0, 10.0, 20.0, 40.0])
    load = np.zeros((4, 3))
    load[:, 0] = forces
    spool = np.zeros((4, 3))
    spool[:, 0] = 0.9
    extend = solve_batch(spool, load).rod_velocity[:, 0]
    retract_overrun = solve_batch(-spool, load).rod_velocity[:, 0]
    retract_opposed = solve_batch(-spool, -load).rod_velocity[:, 0]
    assert np.all(np.diff(extend) < 0.0)
    assert np.all(np.diff(retract_overrun) < 0.0)  # more negative: faster
    assert np.all(np.diff(retract_opposed) > 0.0)


def test_zero_load_splits_the_pump_flow_by_orifice_gain() -> None:
    """F = 0: every orifice sees Δp = P_s, so with gains g_i = κ_i C_d √(2/ρ) A_m x_i and
    g_b = C_d √(2/ρ) A_eff, exactly P_s = (Q_p/Σg)² and Q_i = Q_p g_i/Σg. Retracting
    meters through κ_r < κ_e, so at partial opening it takes less flow than extending at
    the same |s|; at full stroke the centre is shut, all of Q_p enters the cylinder and
    v(−s)/v(s) = −A_p/A_a exactly."""
    for magnitude in np.linspace(0.16, 1.0, 43):
        s = np.full(3, magnitude)
        x = openings(s)
        centre = (1 - x) ** PARAMS.bypass_exponent
        bypass = 0.0 if centre.min() == 0 else (
            ORIFICE * PARAMS.bypass_area / math.sqrt(np.sum(centre**-2)))
        for sign, kappa, area in ((1.0, KAPPA_EXTEND, A_P), (-1.0, KAPPA_RETRACT, A_A)):
            gain = kappa * METERING * x
            state = solve(tuple(sign * s))
            total = gain.sum() + bypass
            assert state.supply_pressure == pytest.approx((Q_P / total) ** 2, rel=1e-9)
            np.testing.assert_allclose(state.metering_flow, Q_P * gain / total, rtol=1e-9,
                                       atol=1e-20)
            assert state.bypass_flow == pytest.approx(Q_P * bypass / total, rel=1e-9, abs=1e-20)
            np.testing.assert_allclose(state.rod_velocity, sign * Q_P * gain / total / area,
                                       rtol=1e-9, atol=1e-20)
    s = np.array([0.8, 0.8, 0.8])  # partial: the return edge costs retraction flow
    extend, retract = solve(tuple(s)), solve(tuple(-s))
    assert np.all(retract.metering_flow < extend.metering_flow)
    full = np.eye(3)  # full stroke, one valve at a time: pure flow source
    for valve in range(3):
        extend, retract = solve(tuple(full[valve])), solve(tuple(-full[valve]))
        assert extend.metering_flow[valve] == pytest.approx(Q_P, rel=1e-12)
        assert retract.metering_flow[valve] == pytest.approx(Q_P, rel=1e-12)
        assert retract.rod_velocity[valve] / extend.rod_velocity[valve] == pytest.approx(
            -A_P / A_A, rel=1e-12)


def test_a_second_valve_takes_flow_from_the_first() -> None:
    opening = np.linspace(0.0, 1.0, 41)
    s = np.zeros((41, 3))
    s[:, 0], s[:, 1] = 1.0, opening
    first = solve_batch(s, np.zeros((41, 3))).rod_velocity[:, 0]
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
    # P_L just under P_r: both edges pass κ_e C_d √(2/ρ) A_m √(P_r − P_L), the relief the rest.
    margin = 0.1e5
    creeping = solve((1.0, 0, 0), ((PARAMS.relief_pressure - margin) * A_P, 0, 0))
    flow = KAPPA_EXTEND * METERING * math.sqrt(margin)
    assert creeping.supply_pressure == PARAMS.relief_pressure
    assert creeping.rod_velocity[0] == pytest.approx(flow / A_P)
    assert creeping.relief_flow == pytest.approx(Q_P - flow)


def test_flow_is_conserved_and_pressure_bounded() -> None:
    s, force = random_cases(3000, max_force=300.0, seed=0)
    batch = solve_batch(s, force)
    for i in range(len(s)):
        state = row(batch, i)
        assert residual(state) <= 1e-9
        assert 0.0 <= state.supply_pressure <= PARAMS.relief_pressure
        assert np.all(state.metering_flow >= 0.0)
        assert np.all(state.rod_velocity * np.sign(s[i]) >= 0.0)
        assert state.relief_flow >= 0.0 and state.makeup_flow >= 0.0
        assert state.relief_flow == 0.0 or state.supply_pressure == PARAMS.relief_pressure
        assert state.makeup_flow == 0.0 or state.supply_pressure == 0.0
    assert np.count_nonzero(batch.relief_flow) > 50 and np.count_nonzero(batch.makeup_flow) > 50


def test_supply_pressure_is_the_root_of_the_flow_balance() -> None:
    """Against a direct brentq on Q_b(P) + Σ Q_i(P) − Q_p, from the orifice equations
    with meter-out: Q_i = κ_i C_d √(2/ρ) A_m x_i √(max(P − P_L,i, 0))."""
    checked = 0
    cases = random_cases(500, max_force=100.0, seed=1)
    batch = solve_batch(*cases)
    for i, (s, force) in enumerate(zip(*cases, strict=True)):
        x = openings(s)
        p_load = np.where(s >= 0, force / A_P, -force / A_A)
        kappa = np.where(s >= 0, KAPPA_EXTEND, KAPPA_RETRACT)
        centre = (1 - x) ** PARAMS.bypass_exponent
        a_eff = 0.0 if centre.min() == 0 else PARAMS.bypass_area / math.sqrt(np.sum(centre**-2))

        def balance(p: float, gain: np.ndarray = kappa * METERING * x,
                    p_load: np.ndarray = p_load, a_eff: float = a_eff) -> float:
            flow = gain * np.sqrt(np.maximum(p - p_load, 0))
            return float(ORIFICE * a_eff * math.sqrt(p) + flow.sum() - Q_P)

        state = row(batch, i)
        if 0.0 < state.supply_pressure < PARAMS.relief_pressure:
            root = brentq(balance, 0.0, PARAMS.relief_pressure, xtol=1e-9, rtol=1e-14)
            assert state.supply_pressure == pytest.approx(root, rel=1e-7, abs=1e-3)
            checked += 1
    assert checked > 200


def test_overrunning_loads_beyond_the_pump_draw_from_tank() -> None:
    """Retracting under a large pushing force: P_L = −F/A_a < 0 at every valve; at P_s = 0
    the valves, throttled by their return edges, still pass 3 κ_r C_d √(2/ρ) A_m √(F/A_a)
    > Q_p and the anti-cavitation checks make up the difference."""
    force = 250.0
    state = solve((-1.0, -1.0, -1.0), (force, force, force))
    flow = KAPPA_RETRACT * METERING * math.sqrt(force / A_A)
    assert state.supply_pressure == 0.0
    np.testing.assert_allclose(state.metering_flow, flow, rtol=1e-12)
    assert state.makeup_flow == pytest.approx(3 * flow - Q_P)


def test_meter_out_holds_back_an_overrunning_load_at_relief_pressure() -> None:
    """From first principles, at a supply pressure fixed by the relief valve: valve 0 at
    full stroke against a load above P_r shuts the centre and stalls, so P_s = P_r; valve 1
    retracts at x = 0.15 with an overrunning (pulling-in) load, valve 2 extends at x = 0.15
    against a resisting one. Each rod speed is the brentq solution of the two orifices and
    the force balance (`two_edge_velocity`), with both chambers above tank pressure. A
    meter-in-only valve would let the overrunning load run away at 1/κ_r = 1.84 times
    this speed."""
    x = 0.15
    d = np.array(PARAMS.dead_zone)
    s = np.array([1.0, -(d[1] + x * (1 - d[1])), d[2] + x * (1 - d[2])])
    force = np.array([1.1 * PARAMS.relief_pressure * A_P, 50.0, 120.0])
    state = row(CIRCUIT.solve(s[None], force[None]), 0)
    assert state.supply_pressure == PARAMS.relief_pressure
    assert state.bypass_flow == 0.0
    assert state.rod_velocity[0] == 0.0
    np.testing.assert_allclose(openings(s), (1.0, x, x), rtol=1e-12)
    for valve, extend in ((1, False), (2, True)):
        velocity, p_in, p_out = two_edge_velocity(PARAMS.relief_pressure, force[valve], x,
                                                  extend)
        assert p_in > 0.0 and p_out > 0.0  # no chamber cavitates: the equations hold
        assert state.rod_velocity[valve] == pytest.approx(velocity, rel=1e-9)
        area = A_P if extend else A_A
        assert state.metering_flow[valve] == pytest.approx(abs(velocity) * area, rel=1e-9)
        meter_in = METERING * x * math.sqrt(PARAMS.relief_pressure - state.load_pressure[valve])
        kappa = KAPPA_EXTEND if extend else KAPPA_RETRACT
        assert abs(velocity) == pytest.approx(kappa * meter_in / area, rel=1e-9)
    assert state.rod_velocity[1] < 0.0 < state.rod_velocity[2]
    assert state.relief_flow == pytest.approx(Q_P - state.metering_flow.sum(), rel=1e-9)
    assert state.relief_flow > 0.0
    assert 1.83 < 1.0 / KAPPA_RETRACT < 1.84


def test_rod_speed_is_the_two_edge_solution_at_the_solved_supply_pressure() -> None:
    """Every moving cylinder, over random spools and loads: given the public P_s, the rod
    velocity equals the first-principles two-edge solution (`two_edge_velocity`); a load
    P_s cannot overcome stalls the rod."""
    moving = stalled = 0
    cases = random_cases(300, max_force=100.0, seed=2)
    batch = solve_batch(*cases)
    for i, (s, force) in enumerate(zip(*cases, strict=True)):
        state = row(batch, i)
        x = openings(s)
        for valve in range(3):
            if x[valve] == 0.0:
                continue
            velocity, _, _ = two_edge_velocity(float(state.supply_pressure), float(force[valve]),
                                               float(x[valve]), bool(s[valve] >= 0.0))
            assert state.rod_velocity[valve] == pytest.approx(velocity, rel=1e-8, abs=1e-12)
            moving += velocity != 0.0
            stalled += velocity == 0.0
    assert moving > 200 and stalled > 20


# --- batches ------------------------------------------------------------------------------


def test_each_simulation_uses_its_own_parameters() -> None:
    """Per row: the standby pressure of centred spools (Q_p,i/(C_d √(2/ρ) A_b/√3))², the
    relief pressure P_r,i of a stalled cylinder and the dead zone d_i."""
    params = [PARAMS,
              dataclasses.replace(PARAMS, pump_flow=0.3 * Q_P, relief_pressure=6e5),
              dataclasses.replace(PARAMS, pump_flow=2.0 * Q_P, dead_zone=(0.05, 0.3, 0.1)),
              dataclasses.replace(PARAMS, relief_pressure=15e5, dead_zone=(0.4, 0.0, 0.35))]
    circuit = HydraulicCircuit(params)
    dead_zone = np.array([p.dead_zone for p in params])
    pump = np.array([p.pump_flow for p in params])
    relief = np.array([p.relief_pressure for p in params])
    centred = circuit.solve(0.99 * dead_zone, np.zeros((4, 3)))
    standby = (pump / (ORIFICE * PARAMS.bypass_area / math.sqrt(3.0))) ** 2
    np.testing.assert_allclose(centred.supply_pressure, standby, rtol=1e-9)
    np.testing.assert_array_equal(centred.metering_flow, 0.0)
    np.testing.assert_allclose(circuit.solve(dead_zone + 1e-3, np.zeros((4, 3))).bypass_flow,
                               pump, rtol=0.1)  # barely open: most flow still bypasses
    assert np.all(circuit.solve(dead_zone + 1e-3, np.zeros((4, 3))).rod_velocity > 0.0)
    stall = np.zeros((4, 3))
    stall[:, 0] = 1.1 * relief * A_P
    stalled = circuit.solve(np.tile((1.0, 0.0, 0.0), (4, 1)), stall)
    np.testing.assert_array_equal(stalled.supply_pressure, relief)
    np.testing.assert_allclose(stalled.relief_flow, pump, rtol=1e-12)


def branch_cases() -> tuple[list[HydraulicParams], np.ndarray, np.ndarray]:
    """Simulations with differing parameters, spools and forces that take every branch of
    the circuit solve, NaN and ∞ included."""
    p = dataclasses.replace
    cases = [
        # all valves closed: the centre bypasses everything (bracketed, low P_s)
        (PARAMS, (0.1, -0.1, 0.2), (30.0, -50.0, 0.0)),
        # stalled at full stroke: relief reached
        (p(PARAMS, relief_pressure=12e5, servo_time_constant=0.02),
         (1.0, 0.0, 0.0), (1.1 * 12e5 * A_P, 0.0, 0.0)),
        # overrunning loads beyond the pump: makeup from tank
        (p(PARAMS, pump_flow=0.3 * Q_P, dead_zone=(0.1, 0.1, 0.1)),
         (-1.0, -1.0, -1.0), (250.0, 250.0, 250.0)),
        # partial openings, moderate loads: bracketed root by Newton
        (p(PARAMS, dead_zone=(0.1, 0.3, 0.2), servo_time_constant=0.06),
         (0.6, -0.5, 0.4), (30.0, -20.0, 10.0)),
        # full stroke shuts the centre: the pump a flow source
        (p(PARAMS, pump_flow=1.5 * Q_P, relief_pressure=8e5), (1.0, 0.0, 0.0), (50.0, 0.0, 0.0)),
        # a NaN force
        (p(PARAMS, pump_flow=0.8 * Q_P), (0.5, 0.5, 0.5), (math.nan, 0.0, 0.0)),
        # other bypass exponents (numpy's root and a general power) on a bracketed root
        (p(PARAMS, bypass_exponent=0.5, relief_pressure=9e5), (0.7, 0.35, -0.6),
         (40.0, 20.0, -60.0)),
        (p(PARAMS, bypass_exponent=1.5, dead_zone=(0.0, 0.25, 0.05)), (-0.3, 0.8, 0.9),
         (-10.0, 5.0, 20.0)),
        # an infinite force and a NaN spool
        (p(PARAMS, pump_flow=1.2 * Q_P), (0.9, -0.2, 0.0), (math.inf, 0.0, 0.0)),
        (p(PARAMS, servo_time_constant=0.1), (math.nan, 0.4, -1.0), (0.0, 10.0, -10.0)),
        # a root right at a node: one valve opening exactly at P_L = 0
        (PARAMS, (0.8, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ]
    return ([c[0] for c in cases], np.array([c[1] for c in cases], dtype=float),
            np.array([c[2] for c in cases], dtype=float))


def test_batch_rows_equal_each_simulation_solved_alone() -> None:
    """Bit-identity: row i of a batch is exactly simulation i solved as a batch of one,
    whatever the other rows hold (other parameters, branches, NaN, ∞) and in any order;
    nothing raises or warns."""
    params, s, force = branch_cases()
    n = len(params)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = HydraulicCircuit(params).solve(s, force)
        alone = [HydraulicCircuit([p]).solve(s[i:i + 1], force[i:i + 1])
                 for i, p in enumerate(params)]
        order = np.random.default_rng(0).permutation(n)
        shuffled = HydraulicCircuit([params[i] for i in order]).solve(s[order], force[order])
        servos = ServoBank(params).advance(s, 0.03)  # the spools as commands
    for i, p in enumerate(params):
        assert np.array_equal(servos[i], ServoBank([p]).advance(s[i:i + 1], 0.03)[0],
                              equal_nan=True)
    for i in range(n):
        for name, together, single, moved in zip(CircuitState._fields, batch, alone[i],
                                                 shuffled, strict=True):
            assert np.array_equal(together[i], single[0], equal_nan=True), (i, name)
            assert np.array_equal(together[i], moved[np.flatnonzero(order == i)[0]],
                                  equal_nan=True), (i, name)
    # every branch is taken
    closed, relief, makeup, bracketed, full, nan_force = (row(batch, i) for i in range(6))
    np.testing.assert_array_equal(closed.metering_flow, 0.0)
    assert closed.bypass_flow == pytest.approx(Q_P, rel=1e-9)
    assert relief.supply_pressure == 12e5 and relief.relief_flow > 0.0
    assert makeup.supply_pressure == 0.0 and makeup.makeup_flow > 0.0
    assert 0.0 < bracketed.supply_pressure < PARAMS.relief_pressure
    assert np.all(bracketed.metering_flow > 0.0)
    assert bracketed.relief_flow == bracketed.makeup_flow == 0.0
    assert full.bypass_flow == 0.0
    assert full.rod_velocity[0] == pytest.approx(1.5 * Q_P / A_P, rel=1e-9)
    assert np.isnan(nan_force.rod_velocity[0])
    finite = [0, 1, 2, 3, 4, 6, 7, 10]
    for i in finite:
        assert all(np.all(np.isfinite(field[i])) for field in batch), i
        assert residual(row(batch, i), params[i].pump_flow) <= 1e-9
    for i in (6, 7):
        assert 0.0 < batch.supply_pressure[i] < params[i].relief_pressure


def test_returned_state_owns_its_arrays() -> None:
    circuit = HydraulicCircuit([PARAMS] * 2)
    first = circuit.solve(np.full((2, 3), 0.5), np.zeros((2, 3)))
    kept = [field.copy() for field in first]
    circuit.solve(np.full((2, 3), -0.9), np.full((2, 3), 40.0))
    for field, copy in zip(first, kept, strict=True):
        np.testing.assert_array_equal(field, copy)
