"""The hydraulic truth model against orifice physics and the servo's closed-form response,
on batches of simulations (a single run is a batch of one)."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from typing import Any, NamedTuple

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
#: The excavator's strokes [m] (models/excavator) and a stroke in the middle of each.
STROKES = ((0.0, 0.09), (0.0, 0.08), (0.0, 0.07))
MID = (0.045, 0.04, 0.035)
CIRCUIT = HydraulicCircuit([PARAMS], STROKES)
Q_P = PARAMS.pump_flow
P_T, P_R = PARAMS.tank_pressure, PARAMS.relief_pressure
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


def solve(s: tuple[float, ...], force: tuple[float, ...] = (0.0, 0.0, 0.0),
          stroke: tuple[float, ...] = MID) -> CircuitState:
    """One simulation with the default parameters, solved as a batch of one."""
    return row(CIRCUIT.solve(np.array([s], dtype=float), np.array([force], dtype=float),
                             np.array([stroke], dtype=float)), 0)


def solve_batch(s: np.ndarray, force: np.ndarray) -> CircuitState:
    """n simulations with the default parameters at mid-stroke: s and force (n, 3)."""
    return HydraulicCircuit([PARAMS] * len(s), STROKES).solve(s, force,
                                                              np.tile(MID, (len(s), 1)))


def residual(state: CircuitState, pump_flow: float = Q_P) -> float:
    """Q_p − (Σ Q_i + Q_b + Q_r − Σ Q_m), relative to Q_p, of one simulation."""
    out = (state.cylinder_flow.sum() + state.bypass_flow + state.relief_flow
           - state.makeup_flow.sum())
    return float(abs(pump_flow - out) / pump_flow)


def openings(s: np.ndarray) -> np.ndarray:
    """Metering openings x = clip((|s| − d)/(1 − d), 0, 1) [-], (3,)."""
    dead_zone = np.array(PARAMS.dead_zone)
    return np.clip((np.abs(s) - dead_zone) / (1 - dead_zone), 0.0, 1.0)


class Cylinder(NamedTuple):
    """One cylinder fed at a given supply pressure, from first principles."""

    velocity: float  # v [m/s], positive extending
    inlet: float  # π_in [Pa] above tank
    outlet: float  # π_out [Pa] above tank
    supply_flow: float  # Q_s [m³/s] through the meter-in edge
    makeup: float  # Q_m [m³/s] through the make-up check


def cylinder(p_supply: float, force: float, x: float, extend: bool) -> Cylinder:
    """A cylinder fed at P_s = P_T + p_supply through a supply edge and drained to tank
    through a return edge, both of area A_m x, from first principles: Q_s = METERING x
    √(P_s − p_in), A_out |v| = METERING x √(p_out − P_T), A_in |v| = Q_s + Q_m and
    (p_A − P_T) A_p − (p_B − P_T) A_a = F, solved by brentq on p_out with no make-up
    (Q_m = 0); if that leaves the inlet below tank, the make-up check holds it at P_T
    (Q_m ≥ 0). A load that P_s cannot overcome is held by the check valve (v = 0)."""
    a_in, a_out, sign = (A_P, A_A, 1.0) if extend else (A_A, A_P, -1.0)
    gain, load = METERING * x, sign * force  # the load opposing the motion

    def inlet_pressure(p_out: float) -> float:
        return p_supply - (a_in / a_out) ** 2 * p_out

    def force_balance(p_out: float) -> float:  # decreasing in p_out
        return inlet_pressure(p_out) * a_in - p_out * a_out - load

    if gain == 0.0 or force_balance(0.0) <= 0.0:
        return Cylinder(0.0, load / a_in, 0.0, 0.0, 0.0)
    p_out = brentq(force_balance, 0.0, (p_supply * a_in + abs(load)) / a_out,
                   xtol=1e-12, rtol=1e-14)
    if inlet_pressure(p_out) >= 0.0:
        speed = gain * math.sqrt(p_out) / a_out
        return Cylinder(sign * speed, inlet_pressure(p_out), p_out, a_in * speed, 0.0)
    p_out = -load / a_out  # the inlet at tank pressure: the outlet carries the load
    speed = gain * math.sqrt(p_out) / a_out
    supply_flow = gain * math.sqrt(p_supply)
    return Cylinder(sign * speed, 0.0, p_out, supply_flow, a_in * speed - supply_flow)


def chambers(state: CircuitState, valve: int, extend: bool) -> tuple[float, float]:
    """(π_in, π_out) [Pa] above tank of one cylinder of a solution."""
    p_a, p_b = state.pressure_a[valve] - P_T, state.pressure_b[valve] - P_T
    return (float(p_a), float(p_b)) if extend else (float(p_b), float(p_a))


def random_cases(n: int, max_force: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n random spool positions and forces, (n, 3) each."""
    rng = np.random.default_rng(seed)
    cases = [(rng.uniform(-1, 1, 3), rng.uniform(-max_force, max_force, 3)) for _ in range(n)]
    return np.array([s for s, _ in cases]), np.array([f for _, f in cases])


# --- parameters ---------------------------------------------------------------------------


def test_areas_and_override() -> None:
    assert PARAMS.piston_area == pytest.approx(math.pi * 0.008**2)
    assert PARAMS.piston_area / PARAMS.annulus_area == pytest.approx(4.0 / 3.0)
    assert P_T == 101_325.0 and PARAMS.vapour_pressure == 1e3  # absolute [Pa]
    params = dataclasses.replace(PARAMS, dead_zone=(0.1, 0.2, 0.3), pump_flow=1e-5)
    assert params.dead_zone == (0.1, 0.2, 0.3)
    assert params.pump_flow == 1e-5


@pytest.mark.parametrize(("changes", "message"), [
    ({"dead_zone": (0.1, 0.2)}, "dead_zone must be 3 values in [0, 1)"),
    ({"dead_zone": (0.1, 0.2, 1.0)}, "dead_zone must be 3 values in [0, 1)"),
    ({"pump_flow": 0.0}, "pump_flow must be positive, got 0.0"),
    ({"oil_density": math.nan}, "oil_density must be positive"),
    ({"rod": 0.016}, "rod (0.016 m) must be thinner than the bore (0.016 m)"),
    ({"tank_pressure": 0.0}, "tank_pressure must be positive"),
    ({"vapour_pressure": 2e5}, "vapour_pressure (200000.0 Pa) must be below the tank "
     "pressure (101325.0 Pa)"),
])
def test_invalid_parameters_are_rejected(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(ModelError, match=re.escape(message)):
        dataclasses.replace(PARAMS, **changes)


def test_empty_batches_and_wrong_shapes_are_rejected() -> None:
    with pytest.raises(ModelError, match="needs the parameters of at least one simulation"):
        ServoBank([])
    with pytest.raises(ModelError, match="needs the parameters of at least one simulation"):
        HydraulicCircuit([], STROKES)
    for strokes in ((0.0, 0.09), ((0.0, 0.09), (0.0, 0.08), (0.07, 0.0))):
        with pytest.raises(ModelError,
                           match=re.escape("stroke_range must be 3 (lower, upper) pairs")):
            HydraulicCircuit([PARAMS], strokes)
    circuit, servo = HydraulicCircuit([PARAMS] * 2, STROKES), ServoBank([PARAMS] * 2)
    assert circuit.n == servo.n == 2
    with pytest.raises(ValueError, match=re.escape("must have shape (2, 3), got (3,)")):
        circuit.solve(np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=re.escape("got (2, 3), (1, 3) and (2, 3)")):
        circuit.solve(np.zeros((2, 3)), np.zeros((1, 3)), np.zeros((2, 3)))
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
    A_eff = A_b/√3, P_s = P_T + (Q_p / (C_d √(2/ρ) A_eff))², whatever the load. The trapped
    chambers hold the load, the unloaded one at tank: p_A = P_T + max(F, 0)/A_p,
    p_B = P_T + max(−F, 0)/A_a."""
    state = solve(s, force)
    np.testing.assert_array_equal(state.cylinder_flow, 0.0)
    np.testing.assert_array_equal(state.rod_velocity, 0.0)
    standby = (Q_P / (ORIFICE * PARAMS.bypass_area / math.sqrt(3.0))) ** 2
    assert state.supply_pressure == pytest.approx(P_T + standby, rel=1e-12)
    assert standby < 1e5
    assert state.bypass_flow == pytest.approx(Q_P, rel=1e-12)
    assert state.relief_flow == 0.0
    np.testing.assert_array_equal(state.makeup_flow, 0.0)
    f = np.array(force)
    np.testing.assert_allclose(state.pressure_a, P_T + np.maximum(f, 0.0) / A_P, rtol=1e-15)
    np.testing.assert_allclose(state.pressure_b, P_T + np.maximum(-f, 0.0) / A_A, rtol=1e-15)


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
    """|s| = 1 shuts the centre: all of Q_p passes the supply edge. With both chambers at
    or above tank, v = Q_p/A_in for any load pressure P_L from −Δp/(1 + (a/b)³) to
    P_r − Δp, Δp = (Q_p/(κ C_d √(2/ρ) A_m))² the drop over both edges at Q_p (0.71 bar
    extending, 1.67 bar retracting): up to 9.29 bar extending, 8.33 bar retracting. Above
    it the relief opens and the rod slows to κ C_d √(2/ρ) A_m √(P_r − P_L)/A_in. Below it
    the overrunning load runs ahead of the pump on its make-up check, at the meter-out speed
    C_d √(2/ρ) A_m √(−f/b)/b, the inlet at tank pressure and P_s = P_T + (Q_p/(C_d √(2/ρ)
    A_m))²."""
    for sign, a, b, kappa in ((1.0, A_P, A_A, KAPPA_EXTEND), (-1.0, A_A, A_P, KAPPA_RETRACT)):
        drop = (Q_P / (kappa * METERING)) ** 2
        limit = P_R - drop
        lowest = -drop / (1.0 + (a / b) ** 3)
        for pressure in (0.999 * lowest, 0.0, 0.5 * limit, 0.999 * limit):
            state = solve((sign, 0, 0), (sign * pressure * a, 0, 0))
            assert state.rod_velocity[0] == pytest.approx(sign * Q_P / a, rel=1e-9)
            assert state.supply_pressure < P_T + P_R
            assert state.bypass_flow == state.relief_flow == 0.0
            np.testing.assert_array_equal(state.makeup_flow, 0.0)
        pressure = limit + 0.2e5
        state = solve((sign, 0, 0), (sign * pressure * a, 0, 0))
        flow = kappa * METERING * math.sqrt(P_R - pressure)
        assert state.supply_pressure == P_T + P_R
        assert state.rod_velocity[0] == pytest.approx(sign * flow / a, rel=1e-9)
        assert state.relief_flow == pytest.approx(Q_P - flow, rel=1e-9)
        pressure = 2.0 * lowest  # f = P_L a < 0: overrunning
        state = solve((sign, 0, 0), (sign * pressure * a, 0, 0))
        speed = METERING * math.sqrt(-pressure * a / b) / b
        assert speed > Q_P / a
        assert state.rod_velocity[0] == pytest.approx(sign * speed, rel=1e-12)
        assert state.supply_pressure == pytest.approx(P_T + (Q_P / METERING) ** 2, rel=1e-12)
        assert state.makeup_flow[0] == pytest.approx(a * speed - Q_P, rel=1e-9)
        assert chambers(state, 0, sign > 0) == pytest.approx((0.0, -pressure * a / b),
                                                              rel=1e-12, abs=1e-9)
    assert 9.28e5 < P_R - (Q_P / (KAPPA_EXTEND * METERING)) ** 2 < 9.30e5
    assert 8.32e5 < P_R - (Q_P / (KAPPA_RETRACT * METERING)) ** 2 < 8.34e5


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
    """F = 0: every orifice sees Δp = P_s − P_T, so with gains g_i = κ_i C_d √(2/ρ) A_m x_i
    and g_b = C_d √(2/ρ) A_eff, exactly P_s = P_T + (Q_p/Σg)² and Q_i = Q_p g_i/Σg.
    Retracting meters through κ_r < κ_e, so at partial opening it takes less flow than
    extending at the same |s|; at full stroke the centre is shut, all of Q_p enters the
    cylinder and v(−s)/v(s) = −A_p/A_a exactly."""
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
            assert state.supply_pressure == pytest.approx(P_T + (Q_P / total) ** 2, rel=1e-12)
            np.testing.assert_allclose(state.cylinder_flow, Q_P * gain / total, rtol=1e-9,
                                       atol=1e-20)
            assert state.bypass_flow == pytest.approx(Q_P * bypass / total, rel=1e-9, abs=1e-20)
            np.testing.assert_allclose(state.rod_velocity, sign * Q_P * gain / total / area,
                                       rtol=1e-9, atol=1e-20)
            np.testing.assert_array_equal(state.makeup_flow, 0.0)
    s = np.array([0.8, 0.8, 0.8])  # partial: the return edge costs retraction flow
    extend, retract = solve(tuple(s)), solve(tuple(-s))
    assert np.all(retract.cylinder_flow < extend.cylinder_flow)
    full = np.eye(3)  # full stroke, one valve at a time: pure flow source
    for valve in range(3):
        extend, retract = solve(tuple(full[valve])), solve(tuple(-full[valve]))
        assert extend.cylinder_flow[valve] == pytest.approx(Q_P, rel=1e-12)
        assert retract.cylinder_flow[valve] == pytest.approx(Q_P, rel=1e-12)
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
    np.testing.assert_allclose(both.cylinder_flow, (Q_P / 2, Q_P / 2, 0.0), rtol=1e-9)


def test_stalled_cylinder_opens_the_relief_valve() -> None:
    """A load above P_r A_p with the spool at full stroke (centre shut): the load-holding
    check holds it, p_A = P_T + F/A_p, p_B = P_T, and all of Q_p goes over relief at
    P_T + P_r. Just under it, both edges pass κ_e C_d √(2/ρ) A_m √D, D = P_r − P_L, with
    p_A = P_T + P_L + (1 − κ²) D and p_B = P_T + κ² (A_a/A_p)² D."""
    force = 1.1 * P_R * A_P
    stalled = solve((1.0, 0, 0), (force, 0, 0))
    assert stalled.supply_pressure == P_T + P_R
    np.testing.assert_array_equal(stalled.rod_velocity, 0.0)  # no reverse flow either
    assert stalled.relief_flow == pytest.approx(Q_P, rel=1e-15)
    assert stalled.pressure_a[0] == pytest.approx(P_T + force / A_P, rel=1e-15)
    assert stalled.pressure_b[0] == P_T
    margin = 0.1e5
    creeping = solve((1.0, 0, 0), ((P_R - margin) * A_P, 0, 0))
    flow = KAPPA_EXTEND * METERING * math.sqrt(margin)
    assert creeping.supply_pressure == P_T + P_R
    assert creeping.rod_velocity[0] == pytest.approx(flow / A_P, rel=1e-12)
    assert creeping.relief_flow == pytest.approx(Q_P - flow, rel=1e-12)
    kappa2 = KAPPA_EXTEND**2
    assert chambers(creeping, 0, True) == pytest.approx(
        (P_R - margin + (1 - kappa2) * margin, kappa2 * (A_A / A_P) ** 2 * margin), rel=1e-9)


def test_makeup_check_feeds_an_overrunning_load() -> None:
    """The boom lowered at full stroke under its own weight (F = 47.8 N pushing, the rod
    going in): the cap side carries the load, p_A = P_T + F/A_p, and the meter-out edge
    alone sets the speed, v = −C_d √(2/ρ) A_m √(F/A_p)/A_p = −90.7 mm/s, faster than the
    pump could fill the rod side (Q_p/A_a = 55.3 mm/s). The supply edge passes all of Q_p
    at P_s = P_T + (Q_p/(C_d √(2/ρ) A_m))² (the centre is shut), and the make-up check
    feeds the rest, A_a |v| − Q_p, holding the rod side at p_B = P_T: no chamber falls
    below the tank pressure, let alone the vapour pressure. Three such valves, each with
    a 250 N load, share the pump: Q_p/3 each through the supply edges."""
    force = 47.8
    state = solve((-1.0, 0.0, 0.0), (force, 0.0, 0.0))
    speed = METERING * math.sqrt(force / A_P) / A_P
    assert state.rod_velocity[0] == pytest.approx(-speed, rel=1e-12)
    assert 0.0906 < speed < 0.0908 and Q_P / A_A < 0.0554
    assert state.supply_pressure == pytest.approx(P_T + (Q_P / METERING) ** 2, rel=1e-12)
    assert state.makeup_flow[0] == pytest.approx(A_A * speed - Q_P, rel=1e-12)
    assert state.pressure_b[0] == P_T
    assert state.pressure_a[0] == pytest.approx(P_T + force / A_P, rel=1e-15)
    assert state.bypass_flow == state.relief_flow == 0.0
    assert residual(state) < 1e-15
    force = 250.0
    three = solve((-1.0, -1.0, -1.0), (force, force, force))
    speed = METERING * math.sqrt(force / A_P) / A_P
    np.testing.assert_allclose(three.rod_velocity, -speed, rtol=1e-12)
    assert three.supply_pressure == pytest.approx(P_T + (Q_P / (3 * METERING)) ** 2,
                                                  rel=1e-12)
    np.testing.assert_allclose(three.makeup_flow, A_A * speed - Q_P / 3, rtol=1e-12)
    np.testing.assert_array_equal(three.pressure_b, P_T)


def test_a_cylinder_at_its_stroke_end_takes_no_flow() -> None:
    """At (or beyond) an end of its stroke, with its spool driving into that end, a
    cylinder takes no flow: at full spool stroke the centre is shut, the supply pressure
    rises to P_T + P_r and all of Q_p goes over relief; at half stroke the restricted
    centre passes it all at P_s = P_T + (Q_p/(C_d √(2/ρ) A_eff))², A_eff = A_b/√(2 +
    (1 − x)⁻⁴). The inlet chamber sees P_s, the outlet the tank. Driven away from the end
    the cylinder moves exactly as at mid-stroke."""
    force = 20.0
    for valve in range(3):
        for end, sign in ((1, 1.0), (0, -1.0)):
            for beyond in (0.0, 1e-4):
                stroke = np.array(MID)
                stroke[valve] = STROKES[valve][end] + sign * beyond
                s, f = np.zeros(3), np.zeros(3)
                s[valve], f[valve] = sign, sign * force
                full = solve(tuple(s), tuple(f), tuple(stroke))
                assert full.rod_velocity[valve] == full.cylinder_flow[valve] == 0.0
                assert full.supply_pressure == P_T + P_R
                assert full.relief_flow == Q_P and full.bypass_flow == 0.0
                assert chambers(full, valve, sign > 0) == (P_R, 0.0)
                x = 0.5
                s[valve] = sign * (PARAMS.dead_zone[valve] + x * (1 - PARAMS.dead_zone[valve]))
                half = solve(tuple(s), tuple(f), tuple(stroke))
                a_eff = PARAMS.bypass_area / math.sqrt(2.0 + (1.0 - x) ** -4)
                standby = (Q_P / (ORIFICE * a_eff)) ** 2
                assert half.cylinder_flow[valve] == 0.0 and half.relief_flow == 0.0
                assert half.supply_pressure == pytest.approx(P_T + standby, rel=1e-12)
                assert half.bypass_flow == pytest.approx(Q_P, rel=1e-12)
                away = solve(tuple(-s), tuple(f), tuple(stroke))
                assert away.rod_velocity[valve] * sign < 0.0
                for got, mid in zip(away, solve(tuple(-s), tuple(f)), strict=True):
                    np.testing.assert_array_equal(got, mid)


def test_flow_is_conserved_and_pressures_are_bounded() -> None:
    """Over random spools and loads: the pump's balance Q_p = Σ Q_i + Q_b + Q_r − Σ Q_m
    to machine precision, P_T < P_s ≤ P_T + P_r, every chamber at or above P_T > p_v, the
    make-up check open only on an inlet chamber at P_T, the relief only at P_T + P_r."""
    s, force = random_cases(3000, max_force=300.0, seed=0)
    batch = solve_batch(s, force)
    for i in range(len(s)):
        state = row(batch, i)
        assert residual(state) <= 1e-12
        assert P_T < state.supply_pressure <= P_T + P_R
        assert np.all(state.pressure_a >= P_T) and np.all(state.pressure_b >= P_T)
        assert np.all(state.cylinder_flow >= 0.0) and np.all(state.makeup_flow >= 0.0)
        assert np.all(state.rod_velocity * np.sign(s[i]) >= 0.0)
        inlet = np.where(s[i] >= 0, state.pressure_a, state.pressure_b)
        assert np.all(inlet[state.makeup_flow > 0.0] == P_T)
        assert state.relief_flow >= 0.0
        assert state.relief_flow == 0.0 or state.supply_pressure == P_T + P_R
    assert PARAMS.vapour_pressure < P_T
    assert np.count_nonzero(batch.relief_flow) > 50
    assert np.count_nonzero(batch.makeup_flow.sum(axis=1)) > 500


def test_supply_pressure_is_the_root_of_the_flow_balance() -> None:
    """Against a direct brentq on Q_b(P) + Σ Q_s,i(P) − Q_p, each supply-edge flow Q_s,i
    from the first-principles cylinder (`cylinder`: the edges, the force balance and the
    make-up check)."""
    checked = 0
    cases = random_cases(200, max_force=100.0, seed=1)
    batch = solve_batch(*cases)
    for i, (s, force) in enumerate(zip(*cases, strict=True)):
        x = openings(s)
        centre = (1 - x) ** PARAMS.bypass_exponent
        a_eff = 0.0 if centre.min() == 0 else PARAMS.bypass_area / math.sqrt(np.sum(centre**-2))

        def balance(p: float, s: np.ndarray = s, force: np.ndarray = force,
                    x: np.ndarray = x, a_eff: float = a_eff) -> float:
            flows = [cylinder(p, force[v], x[v], bool(s[v] >= 0)).supply_flow for v in range(3)]
            return float(ORIFICE * a_eff * math.sqrt(p) + sum(flows) - Q_P)

        state = row(batch, i)
        if state.supply_pressure < P_T + P_R:
            root = brentq(balance, 0.0, P_R, xtol=1e-9, rtol=1e-14)
            assert state.supply_pressure - P_T == pytest.approx(root, rel=1e-7, abs=1e-3)
            checked += 1
    assert checked > 100


def test_meter_out_holds_back_an_overrunning_load_at_relief_pressure() -> None:
    """From first principles, at a supply pressure fixed by the relief valve: valve 0 at
    full stroke against a load above P_r shuts the centre and stalls, so P_s = P_T + P_r;
    valve 1 retracts at x = 0.15 with an overrunning (pulling-in) load, valve 2 extends at
    x = 0.15 against a resisting one. Each rod speed is the brentq solution of the two
    orifices and the force balance (`cylinder`), with both chambers above tank pressure. A
    meter-in-only valve would let the overrunning load run away at 1/κ_r = 1.84 times
    this speed."""
    x = 0.15
    d = np.array(PARAMS.dead_zone)
    s = np.array([1.0, -(d[1] + x * (1 - d[1])), d[2] + x * (1 - d[2])])
    force = np.array([1.1 * P_R * A_P, 50.0, 120.0])
    state = solve(tuple(s), tuple(force))
    assert state.supply_pressure == P_T + P_R
    assert state.bypass_flow == 0.0
    assert state.rod_velocity[0] == 0.0
    np.testing.assert_allclose(openings(s), (1.0, x, x), rtol=1e-12)
    for valve, extend in ((1, False), (2, True)):
        expected = cylinder(P_R, force[valve], x, extend)
        assert expected.inlet > 0.0 and expected.outlet > 0.0 and expected.makeup == 0.0
        assert state.rod_velocity[valve] == pytest.approx(expected.velocity, rel=1e-9)
        area = A_P if extend else A_A
        assert state.cylinder_flow[valve] == pytest.approx(abs(expected.velocity) * area,
                                                           rel=1e-9)
        load = (1.0 if extend else -1.0) * force[valve] / area
        kappa = KAPPA_EXTEND if extend else KAPPA_RETRACT
        assert abs(expected.velocity) == pytest.approx(
            kappa * METERING * x * math.sqrt(P_R - load) / area, rel=1e-9)
    assert state.rod_velocity[1] < 0.0 < state.rod_velocity[2]
    assert state.relief_flow == pytest.approx(Q_P - state.cylinder_flow.sum(), rel=1e-9)
    assert state.relief_flow > 0.0
    assert 1.83 < 1.0 / KAPPA_RETRACT < 1.84


def test_every_cylinder_is_the_first_principles_solution_at_the_solved_supply() -> None:
    """Every open cylinder, over random spools and loads: given the public P_s, its rod
    velocity, chamber pressures, supply-edge and make-up flows equal the first-principles
    solution (`cylinder`); a load P_s cannot overcome stalls the rod, an overrunning one
    beyond the meter-in edge opens the make-up check."""
    moving = stalled = makeup = 0
    cases = random_cases(300, max_force=100.0, seed=2)
    batch = solve_batch(*cases)
    for i, (s, force) in enumerate(zip(*cases, strict=True)):
        state = row(batch, i)
        x = openings(s)
        for valve in range(3):
            if x[valve] == 0.0:
                continue
            extend = bool(s[valve] >= 0.0)
            expected = cylinder(float(state.supply_pressure - P_T), float(force[valve]),
                                float(x[valve]), extend)
            assert state.rod_velocity[valve] == pytest.approx(expected.velocity, rel=1e-8,
                                                              abs=1e-12)
            assert chambers(state, valve, extend) == pytest.approx(
                (expected.inlet, expected.outlet), rel=1e-8, abs=1e-3)
            supply_flow = state.cylinder_flow[valve] - state.makeup_flow[valve]
            assert supply_flow == pytest.approx(expected.supply_flow, rel=1e-8, abs=1e-16)
            assert state.makeup_flow[valve] == pytest.approx(expected.makeup, rel=1e-8,
                                                             abs=1e-16)
            moving += expected.velocity != 0.0
            stalled += expected.velocity == 0.0
            makeup += expected.makeup > 0.0
    assert moving > 200 and stalled > 20 and makeup > 50


def test_chamber_pressures_balance_the_load() -> None:
    """(p_A − P_T) A_p − (p_B − P_T) A_a = F for every cylinder off its stroke ends: moving,
    stalled, fed by its make-up check or with its spool centred; at an end the stop takes
    the rest, pushing the rod back from the end (a force ≥ 0 against the spool's
    direction)."""
    rng = np.random.default_rng(4)
    s, force = random_cases(2000, max_force=150.0, seed=3)
    stroke = rng.choice([0.0, 0.5, 1.0], (2000, 3), p=[0.1, 0.8, 0.1]) * [0.09, 0.08, 0.07]
    batch = HydraulicCircuit([PARAMS] * 2000, STROKES).solve(s, force, stroke)
    hydraulic = (batch.pressure_a - P_T) * A_P - (batch.pressure_b - P_T) * A_A
    at_end = np.where(s >= 0, stroke >= np.array(STROKES)[:, 1], stroke <= 0.0)
    at_end &= openings(s) > 0.0  # a centred spool drives into no end
    off = ~at_end
    np.testing.assert_allclose(hydraulic[off], force[off], rtol=1e-9, atol=1e-9)
    stop = np.where(s >= 0, hydraulic - force, force - hydraulic)[at_end]
    assert np.all(stop >= -1e-9) and at_end.sum() > 200


def test_power_in_covers_power_out() -> None:
    """Energy, over random spools, loads and strokes: the pump's hydraulic power
    (P_s − P_T) Q_p is the mechanical power Σ F_i v_i plus the losses of every orifice,
    each ≥ 0: supply edges (P_s − p_in) Q_s, return edges (p_out − P_T) A_out |v|, the
    centre passage and the relief valve (P_s − P_T) Q; the make-up checks drop nothing. So
    power in ≥ power out, an overrunning load's power (F v < 0) burnt in its return edge."""
    rng = np.random.default_rng(6)
    s, force = random_cases(2000, max_force=200.0, seed=5)
    stroke = rng.choice([0.0, 0.5, 1.0], (2000, 3), p=[0.1, 0.8, 0.1]) * [0.09, 0.08, 0.07]
    state = HydraulicCircuit([PARAMS] * 2000, STROKES).solve(s, force, stroke)
    supply = state.supply_pressure - P_T  # (n,)
    extend = s >= 0
    p_a, p_b = state.pressure_a - P_T, state.pressure_b - P_T
    inlet, outlet = np.where(extend, p_a, p_b), np.where(extend, p_b, p_a)
    supply_flow = state.cylinder_flow - state.makeup_flow
    outflow = np.abs(state.rod_velocity) * np.where(extend, A_A, A_P)
    losses = [(supply[:, None] - inlet) * supply_flow, outlet * outflow,
              (supply * state.bypass_flow)[:, None], (supply * state.relief_flow)[:, None]]
    for loss in losses:
        assert np.all(loss >= -1e-15)
    pump = supply * Q_P
    mechanical = (force * state.rod_velocity).sum(axis=1)
    total = mechanical + sum(loss.sum(axis=1) for loss in losses)
    np.testing.assert_allclose(total, pump, rtol=1e-9)
    assert np.all(pump >= mechanical)
    assert np.count_nonzero(mechanical < 0.0) > 100  # overrunning loads did appear


# --- batches ------------------------------------------------------------------------------


def test_each_simulation_uses_its_own_parameters() -> None:
    """Per row: the standby pressure of centred spools P_T,i + (Q_p,i/(C_d √(2/ρ) A_b/√3))²,
    the relief pressure P_T,i + P_r,i of a stalled cylinder and the dead zone d_i."""
    params = [PARAMS,
              dataclasses.replace(PARAMS, pump_flow=0.3 * Q_P, relief_pressure=6e5),
              dataclasses.replace(PARAMS, pump_flow=2.0 * Q_P, dead_zone=(0.05, 0.3, 0.1),
                                  tank_pressure=1.5e5),
              dataclasses.replace(PARAMS, relief_pressure=15e5, dead_zone=(0.4, 0.0, 0.35))]
    circuit = HydraulicCircuit(params, STROKES)
    dead_zone = np.array([p.dead_zone for p in params])
    pump = np.array([p.pump_flow for p in params])
    relief = np.array([p.relief_pressure for p in params])
    tank = np.array([p.tank_pressure for p in params])
    mid, zeros = np.tile(MID, (4, 1)), np.zeros((4, 3))
    centred = circuit.solve(0.99 * dead_zone, zeros, mid)
    standby = (pump / (ORIFICE * PARAMS.bypass_area / math.sqrt(3.0))) ** 2
    np.testing.assert_allclose(centred.supply_pressure, tank + standby, rtol=1e-12)
    np.testing.assert_array_equal(centred.cylinder_flow, 0.0)
    np.testing.assert_array_equal(centred.pressure_a, np.repeat(tank[:, None], 3, axis=1))
    opened = circuit.solve(dead_zone + 1e-3, zeros, mid)
    np.testing.assert_allclose(opened.bypass_flow, pump, rtol=0.1)  # most still bypasses
    assert np.all(opened.rod_velocity > 0.0)
    stall = np.zeros((4, 3))
    stall[:, 0] = 1.1 * relief * A_P
    stalled = circuit.solve(np.tile((1.0, 0.0, 0.0), (4, 1)), stall, mid)
    np.testing.assert_array_equal(stalled.supply_pressure, tank + relief)
    np.testing.assert_allclose(stalled.relief_flow, pump, rtol=1e-12)


def branch_cases() -> tuple[list[HydraulicParams], np.ndarray, np.ndarray, np.ndarray]:
    """Simulations with differing parameters, spools, forces and strokes that take every
    branch of the circuit solve, NaN and ∞ included."""
    p = dataclasses.replace
    ends = (0.09, 0.0, 0.07)  # boom at its upper end, stick at its lower, bucket at its upper
    cases = [
        # all valves closed: the centre bypasses everything (bracketed, low P_s)
        (PARAMS, (0.1, -0.1, 0.2), (30.0, -50.0, 0.0), MID),
        # stalled at full stroke: relief reached
        (p(PARAMS, relief_pressure=12e5, servo_time_constant=0.02),
         (1.0, 0.0, 0.0), (1.1 * 12e5 * A_P, 0.0, 0.0), MID),
        # overrunning loads beyond the pump: make-up from tank
        (p(PARAMS, pump_flow=0.3 * Q_P, dead_zone=(0.1, 0.1, 0.1)),
         (-1.0, -1.0, -1.0), (250.0, 250.0, 250.0), MID),
        # partial openings, moderate loads: bracketed root by Newton
        (p(PARAMS, dead_zone=(0.1, 0.3, 0.2), servo_time_constant=0.06),
         (0.6, -0.5, 0.4), (30.0, -20.0, 10.0), MID),
        # full stroke shuts the centre: the pump a flow source
        (p(PARAMS, pump_flow=1.5 * Q_P, relief_pressure=8e5), (1.0, 0.0, 0.0), (50.0, 0.0, 0.0),
         MID),
        # a NaN force
        (p(PARAMS, pump_flow=0.8 * Q_P), (0.5, 0.5, 0.5), (math.nan, 0.0, 0.0), MID),
        # other bypass exponents (numpy's root and a general power) on a bracketed root
        (p(PARAMS, bypass_exponent=0.5, relief_pressure=9e5), (0.7, 0.35, -0.6),
         (40.0, 20.0, -60.0), MID),
        (p(PARAMS, bypass_exponent=1.5, dead_zone=(0.0, 0.25, 0.05)), (-0.3, 0.8, 0.9),
         (-10.0, 5.0, 20.0), MID),
        # an infinite force and a NaN spool
        (p(PARAMS, pump_flow=1.2 * Q_P), (0.9, -0.2, 0.0), (math.inf, 0.0, 0.0), MID),
        (p(PARAMS, servo_time_constant=0.1), (math.nan, 0.4, -1.0), (0.0, 10.0, -10.0), MID),
        # a root right at a node: one valve opening exactly at P_L = 0
        (PARAMS, (0.8, 0.0, 0.0), (0.0, 0.0, 0.0), MID),
        # every cylinder at a stroke end, driven into it: relief
        (p(PARAMS, tank_pressure=2e5), (1.0, -0.7, 0.5), (40.0, -10.0, 5.0), ends),
        # driven into one end (partial spool, raised standby), away from the others, one
        # of them overrunning onto its make-up check, and a NaN stroke
        (p(PARAMS, relief_pressure=11e5), (0.6, 0.9, -0.8), (20.0, -60.0, 30.0),
         (0.09, 0.0, math.nan)),
    ]
    return ([c[0] for c in cases], np.array([c[1] for c in cases], dtype=float),
            np.array([c[2] for c in cases], dtype=float),
            np.array([c[3] for c in cases], dtype=float))


def test_batch_rows_equal_each_simulation_solved_alone() -> None:
    """Bit-identity: row i of a batch is exactly simulation i solved as a batch of one,
    whatever the other rows hold (other parameters, branches, NaN, ∞) and in any order;
    nothing raises or warns."""
    params, s, force, stroke = branch_cases()
    n = len(params)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = HydraulicCircuit(params, STROKES).solve(s, force, stroke)
        alone = [HydraulicCircuit([p], STROKES).solve(s[i:i + 1], force[i:i + 1],
                                                      stroke[i:i + 1])
                 for i, p in enumerate(params)]
        order = np.random.default_rng(0).permutation(n)
        shuffled = HydraulicCircuit([params[i] for i in order], STROKES).solve(
            s[order], force[order], stroke[order])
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
    np.testing.assert_array_equal(closed.cylinder_flow, 0.0)
    assert closed.bypass_flow == pytest.approx(Q_P, rel=1e-9)
    assert relief.supply_pressure == P_T + 12e5 and relief.relief_flow > 0.0
    assert np.all(makeup.makeup_flow > 0.0) and np.all(makeup.pressure_b == P_T)
    assert P_T < bracketed.supply_pressure < P_T + P_R
    assert np.all(bracketed.cylinder_flow > 0.0)
    assert bracketed.relief_flow == 0.0 and np.all(bracketed.makeup_flow == 0.0)
    assert full.bypass_flow == 0.0
    assert full.rod_velocity[0] == pytest.approx(1.5 * Q_P / A_P, rel=1e-9)
    assert np.isnan(nan_force.rod_velocity[0])
    at_ends, mixed = row(batch, 11), row(batch, 12)
    np.testing.assert_array_equal(at_ends.cylinder_flow, 0.0)
    assert at_ends.supply_pressure == 2e5 + P_R and at_ends.relief_flow == Q_P
    assert mixed.cylinder_flow[0] == 0.0 and mixed.rod_velocity[1] > 0.0
    assert mixed.makeup_flow[1] > 0.0 and mixed.rod_velocity[2] < 0.0
    assert P_T < mixed.supply_pressure < P_T + 11e5 and mixed.relief_flow == 0.0
    finite = [0, 1, 2, 3, 4, 6, 7, 10, 11, 12]
    for i in finite:
        assert all(np.all(np.isfinite(field[i])) for field in batch), i
        assert residual(row(batch, i), params[i].pump_flow) <= 1e-12
    for i in (6, 7):
        assert P_T < batch.supply_pressure[i] < P_T + params[i].relief_pressure


def test_returned_state_owns_its_arrays() -> None:
    circuit = HydraulicCircuit([PARAMS] * 2, STROKES)
    mid = np.tile(MID, (2, 1))
    first = circuit.solve(np.full((2, 3), 0.5), np.zeros((2, 3)), mid)
    kept = [field.copy() for field in first]
    circuit.solve(np.full((2, 3), -0.9), np.full((2, 3), 40.0), mid)
    for field, copy in zip(first, kept, strict=True):
        np.testing.assert_array_equal(field, copy)
