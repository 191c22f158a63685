"""The excavator's hydraulics: the truth the controller never sees (the paper's unknown dynamics).

Signal path, per cylinder i ∈ (boom, stick, bucket), all numpy over a batch of n simulations
× 3 cylinders, each simulation with its own `HydraulicParams` (a Monte-Carlo sweep varies the
physics); a single run is a batch of one:

1. **PWM → servo.** The controller sends a normalised command u ∈ [−1, 1]: a pulse of
   width 1.5 ms + 0.5 ms·u in a 20 ms (50 Hz) frame, clipped to 1.0–2.0 ms. A Graupner-class
   micro servo turns it into the valve spool position s ∈ [−1, 1] (`ServoBank`).
2. **Open-centre valve + pump** (`HydraulicCircuit`). One fixed-displacement pump delivers
   Q_p into a three-section open-centre monoblock: the centre (bypass) passage runs through
   the sections in series to tank, the P ports are fed in parallel. A spool past its overlap
   (the dead zone d_i) opens the metering edge P→A (s > 0, extend) or P→B (s < 0, retract)
   and closes its bypass section. The supply pressure P_s balances the flows; pump flow is
   shared by the open valves; an ideal relief valve caps P_s.
3. **Load.** The load pressure comes from the actuator force F_i that MuJoCo reports, and
   the rod velocity from the metered flow; the MuJoCo ``intvelocity`` actuator gets that
   velocity as its ctrl.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dtdc_twin.errors import ModelError
from dtdc_twin.plant import Vector

#: Newton iterations at most; the iteration is monotone and typically stops after 1–4.
_MAX_NEWTON = 50
#: Newton stops once the flow residual is below this fraction of the pump flow.
_FLOW_TOLERANCE = 1e-10
#: Constants as 0-d arrays: numpy broadcasts them faster than Python floats.
_ZERO, _ONE, _MINUS_ONE = np.zeros(()), np.ones(()), -np.ones(())


@dataclass(frozen=True)
class HydraulicParams:
    """Every number of the hydraulic truth model; override field by field with
    `dataclasses.replace`. Untuned values for a 1:14-scale excavator, chosen as follows.

    Attributes:
      pump_flow: Q_p [m³/s]. 0.5 L/min: all of it into one 16 mm bore gives 41 mm/s
        extending and 55 mm/s retracting, inside the 30–60 mm/s of small model machines
        (1 L/min would give 83/111 mm/s).
      relief_pressure: P_r [Pa]. The paper's 10 bar; stall force 201 N pushing, 151 N pulling.
      dead_zone: spool overlap d_i per valve (boom, stick, bucket), normalised stroke [-].
        The paper's characteristics (Fig. 10) have dead zones differing per cylinder.
      servo_time_constant: τ [s] of the servo's first-order lag; micro servos settle in
        ~0.1–0.2 s, τ = 40 ms.
      servo_rate_limit: r [1/s], largest |ṡ| in normalised units. Graupner micro servo:
        60° in 0.12 s = 500°/s, over ±45° of travel for the 1.0–2.0 ms pulses: 500/45.
      discharge_coefficient: C_d [-] of the sharp-edged metering and bypass orifices.
      metering_area: A_m [m²], metering orifice fully open (|s| = 1); 1.2 mm² (Ø 1.24 mm)
        drops 0.5 bar at Q_p; with the return edge the valve costs 0.7 bar extending and
        1.7 bar retracting, leaving 9.3 and 8.3 bar for the load.
      bypass_area: A_b [m²], one section's centre passage fully open; 2.0 mm² (Ø 1.6 mm)
        gives ~0.5 bar standby pressure through the 3 sections in series.
      bypass_exponent: n [-]; a section's centre passage is A_b (1 − x)^n at metering
        opening x. An opposed load stalls its cylinder until the bypass restriction raises
        P_s above P_L, so the dead zone grows with load; n = 2 starts the motion at
        |s| ≈ 0.55–0.65 for 2.5–5 bar and meters over the rest of the stroke (n = 1: ≈ 0.8).
      oil_density: ρ [kg/m³], ISO VG 32 mineral oil.
      bore: piston diameter [m]. rod: rod diameter [m].

    `UNITS` gives each field's SI unit (scenario overrides may be written in any unit of its
    dimension); `PLAUSIBLE` the range a scenario may set it to, in that unit, wide around
    any small or full-size machine: a number outside is most likely in another unit.
    """

    UNITS: ClassVar[dict[str, str]] = {
        "pump_flow": "m³/s", "relief_pressure": "Pa", "dead_zone": "1",
        "servo_time_constant": "s", "servo_rate_limit": "1/s", "discharge_coefficient": "1",
        "metering_area": "m²", "bypass_area": "m²", "bypass_exponent": "1",
        "oil_density": "kg/m³", "bore": "m", "rod": "m"}
    PLAUSIBLE: ClassVar[dict[str, tuple[float, float]]] = {
        "pump_flow": (1e-8, 1e-2), "relief_pressure": (1e4, 1e8), "dead_zone": (0.0, 1.0),
        "servo_time_constant": (1e-4, 10.0), "servo_rate_limit": (0.1, 1e4),
        "discharge_coefficient": (0.1, 1.0), "metering_area": (1e-9, 1e-2),
        "bypass_area": (1e-9, 1e-2), "bypass_exponent": (0.1, 10.0),
        "oil_density": (500.0, 1500.0), "bore": (1e-3, 1.0), "rod": (5e-4, 1.0)}

    pump_flow: float = 0.5e-3 / 60.0
    relief_pressure: float = 10e5
    dead_zone: tuple[float, float, float] = (0.20, 0.15, 0.25)
    servo_time_constant: float = 0.04
    servo_rate_limit: float = 500.0 / 45.0
    discharge_coefficient: float = 0.65
    metering_area: float = 1.2e-6
    bypass_area: float = 2.0e-6
    bypass_exponent: float = 2.0
    oil_density: float = 870.0
    bore: float = 0.016
    rod: float = 0.008

    def __post_init__(self) -> None:
        dead_zone = tuple(float(d) for d in self.dead_zone)
        if len(dead_zone) != 3 or not all(0.0 <= d < 1.0 for d in dead_zone):
            raise ModelError(f"hydraulics: dead_zone must be 3 values in [0, 1), got {dead_zone}")
        object.__setattr__(self, "dead_zone", dead_zone)
        for field in fields(self):
            value = getattr(self, field.name)
            if field.name != "dead_zone" and not (math.isfinite(value) and value > 0.0):
                raise ModelError(f"hydraulics: {field.name} must be positive, got {value}")
        if self.rod >= self.bore:
            raise ModelError(f"hydraulics: rod ({self.rod} m) must be thinner than the bore "
                             f"({self.bore} m)")

    @property
    def piston_area(self) -> float:
        """A_p = π·bore²/4 [m²], the cap side."""
        return math.pi * self.bore**2 / 4.0

    @property
    def annulus_area(self) -> float:
        """A_a = π·(bore² − rod²)/4 [m²], the rod side."""
        return math.pi * (self.bore**2 - self.rod**2) / 4.0


def _batch(params: Sequence[HydraulicParams], component: str) -> tuple[HydraulicParams, ...]:
    """The per-simulation parameters as a tuple, refusing an empty batch."""
    batch = tuple(params)
    if not batch:
        raise ModelError(f"hydraulics: {component} needs the parameters of at least one "
                         "simulation")
    return batch


def _column(values: Sequence[float]) -> Vector:
    """One value per simulation as an (n, 1) column."""
    return np.array(values, dtype=float)[:, None]


class ServoBank:
    """The three valve servos of each simulation: a rate-limited first-order lag from
    command u to spool s,

        ṡ = sat_r((u − s)/τ),   sat_r(z) = min(max(z, −r), r),   u clipped to [−1, 1],

    integrated exactly for u held over dt: while |u − s| > r·τ the servo slews at r, then
    the error decays as exp(−t/τ), never faster than r. Servo backlash is neglected.

    Attributes:
      n: number of simulations.
      time_constant: τ [s], (n, 1), one per simulation.
      rate_limit: r [1/s], (n, 1), one per simulation.
      position: spool positions s [-], (n, 3).
    """

    def __init__(self, params: Sequence[HydraulicParams]) -> None:
        batch = _batch(params, "ServoBank")
        self.n = len(batch)
        self.time_constant = _column([p.servo_time_constant for p in batch])
        self.rate_limit = _column([p.servo_rate_limit for p in batch])
        # Broadcast to (n, 3) once: same-shape operands take numpy's fast loops.
        self._tau = np.repeat(self.time_constant, 3, axis=1)
        self._rate = np.repeat(self.rate_limit, 3, axis=1)
        self._slew_band = self._rate * self._tau  # r·τ [-]
        self.reset()

    def reset(self) -> None:
        """Centre the spools."""
        self.position: Vector = np.zeros((self.n, 3))

    def advance(self, u: ArrayLike, dt: float) -> Vector:
        """Hold the commands over dt and return the new spool positions.

        Args:
          u: normalised PWM commands [-], (n, 3).
          dt: duration [s], ≥ 0, the same for the whole batch.
        Returns:
          s: spool positions at the end [-], (n, 3) (a copy of `position`).
        """
        if dt < 0.0:
            raise ValueError(f"servo: dt must be non-negative, got {dt}")
        target = np.minimum(np.maximum(np.asarray(u, dtype=float), _MINUS_ONE), _ONE)
        if target.shape != self.position.shape:
            raise ValueError(f"servo: u must have shape {self.position.shape}, got "
                             f"{target.shape}")
        tau, rate = self._tau, self._rate
        error = target - self.position
        slew_time = np.minimum(np.maximum((np.abs(error) - self._slew_band) / rate, _ZERO), dt)
        error = (error - np.sign(error) * rate * slew_time) * np.exp((slew_time - dt) / tau)
        self.position = target - error
        return self.position.copy()


class CircuitState(NamedTuple):
    """One solution of the circuit for each simulation, for the actuators and the logs.

    Attributes:
      supply_pressure: P_s [Pa], (n,), pump outlet.
      load_pressure: P_L [Pa], (n, 3), of the side the spool sign selects (A for s ≥ 0).
      metering_flow: Q [m³/s], (n, 3), into each cylinder, ≥ 0.
      bypass_flow: Q_b [m³/s], (n,), pump → tank through the centre passage.
      relief_flow: Q_r [m³/s], (n,), through the relief valve (P_s = P_r).
      makeup_flow: Q_m [m³/s], (n,), drawn from tank by overrunning loads (P_s = 0).
      rod_velocity: v [m/s], (n, 3), positive extending.
    """

    supply_pressure: Vector
    load_pressure: Vector
    metering_flow: Vector
    bypass_flow: Vector
    relief_flow: Vector
    makeup_flow: Vector
    rod_velocity: Vector


class HydraulicCircuit:
    """Pump, relief valve, open-centre valve and the three cylinders of each simulation, in
    steady state; one `HydraulicParams` per simulation.

    Per simulation and cylinder i, with metering opening x_i and the side selected by the
    spool sign:

        x_i   = clip((|s_i| − d_i) / (1 − d_i), 0, 1)
        σ_i   = 1/A_p if s_i ≥ 0 else −1/A_a            signed inverse area [1/m²]
        P_L,i = σ_i F_i                                  P_A = F/A_p, P_B = −F/A_a
        Q_i   = κ_i C_d A_m x_i √(2 max(P_s − P_L,i, 0)/ρ)   load-holding check: no reverse flow
        v_i   = σ_i Q_i

    κ_i is the meter-out throttling: the spool opens the return edge (the other chamber to
    tank) as much as the supply edge. With both edges in series and the force balance
    P_in A_in − P_out A_out = ±F, the rod speed is v = C_d A_m x √(2(P_s A_in ∓ F)/ρ/(A_p³ +
    A_a³)), i.e. a meter-in orifice scaled by κ = √(A_in³/(A_p³ + A_a³)) (0.84 extending,
    0.55 retracting here): a load that overruns is held back by the outlet, as on the machine.

    The bypass sections, A_b c_i with c_i = (1 − x_i)^n, are in series:
    A_eff = A_b (Σ_i c_i⁻²)^(−1/2) and Q_b = C_d A_eff √(2 P_s/ρ), so any spool at full
    stroke shuts the centre (c_i = 0: c_i⁻² = ∞, A_eff = 0). It is handled as a fourth
    orifice, to tank (P_L = 0). P_s balances

        Q_p = Q_b + Σ_i Q_i + Q_r − Q_m,   0 ≤ P_s ≤ P_r.

    g(P) = Q_b + Σ Q_i − Q_p is non-decreasing in P. If g(P_r) < 0 an ideal relief valve
    (no override) holds P_s = P_r and passes Q_r = −g(P_r); if g(0) ≥ 0, overrunning loads
    (P_L < 0) draw more than the pump and anti-cavitation checks feed Q_m = g(0) from tank
    at P_s = 0; otherwise g(P_s) = 0. An overrunning load thus flows faster, a load above
    P_s stalls its cylinder and a heavier one extends slower; at full stroke the centre is
    shut and the pump a flow source, so retracting is faster by A_p/A_a.

    Root finding, row by row of the batch: g is evaluated at the 5 nodes {P_r} ∪ {P_L of
    the open orifices} clipped to [0, P_r] (a closed orifice gives the node 0), sorted; the
    bracket index j is the first node with g ≥ 0 (j = 0: makeup, j = 5: relief). On the
    bracket [a, b] of consecutive nodes with g(a) < 0 ≤ g(b) no orifice opens, and with
    P = a + w² every term is c √(k + w²), k ≥ 0: convex in w, with a finite slope even for
    a term opening at a. Newton in w starts at the chord's zero, left of the root; its first
    step lands right of the root and the next ones decrease quadratically. A row stops once
    |g| ≤ 10⁻¹⁰ Q_p (its w is then frozen, so it gives the same P_s whatever the other rows
    do), after 50 iterations at most. The makeup and relief rows take a = b = 0 or P_r and
    stay frozen; a row that holds NaN comes out NaN without disturbing the others.

    Neglected: tank-line losses (tank at 0 Pa), leakage, relief override,
    oil compressibility and line dynamics (the flow settles instantly next to the servo).

    Attributes:
      params: the hydraulic parameters of each simulation, (n,).
      n: number of simulations.
    """

    def __init__(self, params: Sequence[HydraulicParams]) -> None:
        batch = _batch(params, "HydraulicCircuit")
        self.params = batch
        n = self.n = len(batch)
        extend_gain, retract_gain, bypass_gain = [], [], []
        for p in batch:
            orifice = p.discharge_coefficient * math.sqrt(2.0 / p.oil_density)
            metering = orifice * p.metering_area
            cubes = p.piston_area**3 + p.annulus_area**3
            extend_gain.append(metering * math.sqrt(p.piston_area**3 / cubes))
            retract_gain.append(metering * math.sqrt(p.annulus_area**3 / cubes))
            bypass_gain.append(orifice * p.bypass_area)
        # Per-simulation constants, broadcast once to the shapes they meet (faster loops).
        dead_zone = np.array([p.dead_zone for p in batch])
        self._opening_scale = 1.0 / (1.0 - dead_zone)  # (n, 3)
        self._opening_offset = dead_zone * self._opening_scale
        # Per side, (n, 2, 3): κ C_d √(2/ρ) A_m and the signed inverse area σ.
        self._extend = np.broadcast_to(np.stack(
            [extend_gain, [1.0 / p.piston_area for p in batch]], axis=1)[:, :, None],
            (n, 2, 3)).copy()
        self._retract = np.broadcast_to(np.stack(
            [retract_gain, [-1.0 / p.annulus_area for p in batch]], axis=1)[:, :, None],
            (n, 2, 3)).copy()
        self._bypass_gain = np.array(bypass_gain)  # C_d √(2/ρ) A_b, (n,)
        # numpy's `**` squares for the exponent 2 and takes the root for 0.5: a mixed batch
        # does the same for those rows, so that each row matches its run alone.
        exponent = np.array([p.bypass_exponent for p in batch], dtype=float)
        self._exponent: float | Vector = float(exponent[0])
        self._exact_powers: tuple[tuple[NDArray[np.bool_], Callable[[Vector], Vector]],
                                  ...] = ()
        if np.any(exponent != exponent[0]):
            self._exponent = exponent[:, None]
            self._exact_powers = tuple(
                (mask[:, None], op) for value, op in ((2.0, np.square), (0.5, np.sqrt))
                if (mask := exponent == value).any())
        pump = np.array([p.pump_flow for p in batch])  # Q_p [m³/s]
        relief = np.array([p.relief_pressure for p in batch])  # P_r [Pa]
        self._pump = pump
        self._pump_nodes = np.repeat(pump[:, None], 5, axis=1)
        self._pump_cell = pump[:, None, None].copy()
        self._relief = np.repeat(relief[:, None], 4, axis=1)

        # Work arrays, written in place by every solve (the returned state owns its arrays).
        # Orifices 0–2 meter into the cylinders, orifice 3 is the centre passage (P_L = 0).
        self._load = np.zeros((n, 4))
        self._load_cylinders = self._load[:, :3]
        self._load_row = self._load[:, None, :]
        self._load_column = self._load[:, :, None]
        self._gain = np.zeros((n, 4))
        self._gain_metering = self._gain[:, :3]
        self._gain_bypass = self._gain[:, 3]
        self._gain_row = self._gain[:, None, :]
        self._gain_column = self._gain[:, :, None]
        self._inverse_centre_row = np.zeros((n, 1, 3))
        self._inverse_centre = self._inverse_centre_row[:, 0, :]
        self._inverse_centre_column = self._inverse_centre_row.reshape(n, 3, 1)
        self._centre_sum = np.zeros((n, 1, 1))
        self._centre_sum_flat = self._centre_sum.reshape(n)
        self._clipped = np.zeros((n, 4))
        self._open = np.zeros((n, 4))
        # Per simulation, by column: nodes [0, P_L (4, sorted), P_r, P_r], g at the nodes
        # [−1, g (5), 0], tolerance [∞, ∞, 10⁻¹⁰ Q_p (4), ∞], the relief factor
        # [0 (6), 1] and the makeup one [0, −1, 0 (5)] of the imbalance Q_p − Q_b − Σ Q_i.
        # Row r of flat[_gather + j] holds (a, b, g(a), g(b), tolerance, relief, makeup) of
        # bracket j: for j = 0 (g ≥ 0 at the first node: makeup), a = b = 0; for j = 5
        # (g < 0 at P_r: relief), a = b = P_r; both stay frozen.
        self._table = np.zeros((n, 5, 7))
        self._table[:, 0, 5:] = relief[:, None]
        self._table[:, 1, 0] = -1.0
        self._table[:, 2, :] = np.inf
        self._table[:, 2, 2:6] = (_FLOW_TOLERANCE * pump)[:, None]
        self._table[:, 3, 6] = 1.0
        self._table[:, 4, 1] = -1.0
        self._node_loads = self._table[:, 0, 1:5]
        self._node_column = self._table[:, 0, 1:6, None]
        self._node_excess = self._table[:, 1, 1:6]
        self._excess_row = self._table[:, 1:2, 1:]
        self._flat = self._table.reshape(-1)
        start = 35 * np.arange(n) + 1
        self._gather = np.stack([start - 1, start, start + 6, start + 7, start + 14,
                                 start + 21, start + 28])[:, :, None, None]
        self._matrix = np.zeros((n, 5, 4))
        self._node_flow = np.zeros((n, 5, 1))
        self._node_flow_flat = self._node_flow[:, :, 0]
        self._negative = np.zeros((n, 1, 6), dtype=bool)
        self._roots = np.zeros((2, n, 4, 1))  # √(k + w²) and its inverse, per orifice
        self._root = self._roots[0]
        self._inverse_root = self._roots[1]

    def solve(self, s: ArrayLike, force: ArrayLike) -> CircuitState:
        """Steady state of the circuit of each simulation.

        Args:
          s: spool positions [-], (n, 3), in [−1, 1].
          force: actuator forces F [N], (n, 3), positive pushing the rod out.
        """
        s = np.asarray(s, dtype=float)
        force = np.asarray(force, dtype=float)
        if s.shape != self._load_cylinders.shape or force.shape != s.shape:
            raise ValueError(f"hydraulics: s and force must have shape "
                             f"{self._load_cylinders.shape}, got {s.shape} and {force.shape}")
        with np.errstate(all="ignore"):  # shut centres divide by 0; frozen rows compute junk
            return self._solve(s, force)

    def _solve(self, s: Vector, force: Vector) -> CircuitState:
        side = np.where((s >= _ZERO)[:, None, :], self._extend, self._retract)  # (n, 2, 3)
        opening = np.minimum(
            np.maximum(np.abs(s) * self._opening_scale - self._opening_offset, _ZERO), _ONE)
        closing = _ONE - opening
        centre = closing ** self._exponent
        for rows, power in self._exact_powers:
            np.copyto(centre, power(closing), where=rows)
        np.reciprocal(centre, out=self._inverse_centre)
        np.matmul(self._inverse_centre_row, self._inverse_centre_column, out=self._centre_sum)
        np.divide(self._bypass_gain, np.sqrt(self._centre_sum_flat), out=self._gain_bypass)
        np.multiply(side[:, 0], opening, out=self._gain_metering)
        inverse_area = side[:, 1]
        np.multiply(inverse_area, force, out=self._load_cylinders)

        # g at the nodes, and the bracket index j of each row.
        np.maximum(self._load, _ZERO, out=self._clipped)
        np.minimum(self._clipped, self._relief, out=self._clipped)
        np.sign(self._gain, out=self._open)  # 1 if open, 0 if not: gains are ≥ 0
        np.multiply(self._clipped, self._open, out=self._node_loads)
        self._node_loads.sort(axis=1)  # all ≤ P_r, the last node
        np.subtract(self._node_column, self._load_row, out=self._matrix)
        np.maximum(self._matrix, _ZERO, out=self._matrix)
        np.sqrt(self._matrix, out=self._matrix)
        np.matmul(self._matrix, self._gain_column, out=self._node_flow)
        np.subtract(self._node_flow_flat, self._pump_nodes, out=self._node_excess)
        np.less(self._excess_row, _ZERO, out=self._negative)
        j = self._negative.argmin(axis=2, keepdims=True)  # (n, 1, 1)
        bracket = self._flat[self._gather + j]
        a, b, excess_a, excess_b = bracket[0], bracket[1], bracket[2], bracket[3]  # (n, 1, 1)
        tolerance = bracket[4]

        # Newton in w on [a, b], P = a + w² (see the class docstring).
        coefficient = self._gain_row * (self._load_row < b)  # (n, 1, 4)
        offset = np.maximum(a - self._load_column, _ZERO)  # (n, 4, 1)
        w_max = np.sqrt(b - a)
        w = w_max * excess_a / (excess_a - excess_b)
        for _ in range(_MAX_NEWTON):
            np.sqrt(offset + w * w, out=self._root)
            np.reciprocal(self._root, out=self._inverse_root)
            flow_sums = np.matmul(coefficient, self._roots)  # g + Q_p, g'/w: (2, n, 1, 1)
            excess = flow_sums[0] - self._pump_cell
            moving = np.abs(excess) > tolerance
            if not np.count_nonzero(moving):
                break
            step = w - excess / (w * flow_sums[1])
            np.copyto(w, np.minimum(step, w_max), where=moving)
        p_supply = np.minimum(a + w * w, b)  # (n, 1, 1)

        flow = self._gain * np.sqrt(np.maximum(p_supply[:, 0] - self._load, _ZERO))
        imbalance = self._pump - flow.sum(axis=1)
        relief_makeup = bracket[5:].reshape(2, self.n) * imbalance
        relief_makeup += _ZERO  # no −0.0
        metering = flow[:, :3]
        return CircuitState(p_supply.reshape(self.n), self._load_cylinders.copy(), metering,
                            flow[:, 3], relief_makeup[0], relief_makeup[1],
                            inverse_area * metering)
