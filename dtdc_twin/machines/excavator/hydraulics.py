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
   (the dead zone d_i) opens the metering edges P→A and B→T (s > 0, extend) or P→B and A→T
   (s < 0, retract) and closes its bypass section. Each work port has an anti-cavitation
   make-up check from tank. The supply pressure P_s balances the flows; pump flow is shared
   by the open valves; an ideal relief valve caps P_s. A cylinder at its end of stroke takes
   no flow into that end.
3. **Load.** The chamber pressures p_A, p_B and the rod velocity come from the actuator
   force F_i that MuJoCo reports and the stroke; the MuJoCo ``intvelocity`` actuator gets
   that velocity as its ctrl.

Pressures are absolute [Pa] everywhere (`HydraulicParams.tank_pressure` is the vented
reservoir's 1 atm); flows are in m³/s.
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
_FLOW_TOLERANCE = 1e-13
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
      relief_pressure: P_r [Pa], the relief valve's setting above tank pressure (it vents
        to tank): P_s ≤ P_T + P_r. The paper's 10 bar; stall force 201 N pushing, 151 N
        pulling.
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
      tank_pressure: P_T [Pa, absolute], the reservoir's: vented to the atmosphere
        (101 325 Pa, the standard atmosphere), return-line losses neglected. Every return
        edge drains to it, the make-up checks draw from it, and the atmosphere around the
        rod is at it too.
      vapour_pressure: p_v [Pa, absolute], the oil's vapour pressure, the floor no chamber
        may fall below; 1 kPa assumed (the make-up checks keep every chamber at P_T or
        above, so it bounds the model's validity rather than entering its solution).

    `UNITS` gives each field's SI unit (scenario overrides may be written in any unit of its
    dimension); `PLAUSIBLE` the range a scenario may set it to, in that unit, wide around
    any small or full-size machine: a number outside is most likely in another unit.
    """

    UNITS: ClassVar[dict[str, str]] = {
        "pump_flow": "m³/s", "relief_pressure": "Pa", "dead_zone": "1",
        "servo_time_constant": "s", "servo_rate_limit": "1/s", "discharge_coefficient": "1",
        "metering_area": "m²", "bypass_area": "m²", "bypass_exponent": "1",
        "oil_density": "kg/m³", "bore": "m", "rod": "m", "tank_pressure": "Pa",
        "vapour_pressure": "Pa"}
    PLAUSIBLE: ClassVar[dict[str, tuple[float, float]]] = {
        "pump_flow": (1e-8, 1e-2), "relief_pressure": (1e4, 1e8), "dead_zone": (0.0, 1.0),
        "servo_time_constant": (1e-4, 10.0), "servo_rate_limit": (0.1, 1e4),
        "discharge_coefficient": (0.1, 1.0), "metering_area": (1e-9, 1e-2),
        "bypass_area": (1e-9, 1e-2), "bypass_exponent": (0.1, 10.0),
        "oil_density": (500.0, 1500.0), "bore": (1e-3, 1.0), "rod": (5e-4, 1.0),
        "tank_pressure": (1e4, 1e7), "vapour_pressure": (1.0, 1e5)}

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
    tank_pressure: float = 101_325.0
    vapour_pressure: float = 1e3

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
        if self.vapour_pressure >= self.tank_pressure:
            raise ModelError(f"hydraulics: vapour_pressure ({self.vapour_pressure} Pa) must be "
                             f"below the tank pressure ({self.tank_pressure} Pa)")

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
    Pressures are absolute [Pa], flows [m³/s].

    Attributes:
      supply_pressure: P_s [Pa], (n,), pump outlet, in (P_T, P_T + P_r].
      pressure_a: p_A [Pa], (n, 3), each cylinder's cap (piston) side chamber.
      pressure_b: p_B [Pa], (n, 3), each cylinder's rod (annulus) side chamber.
      cylinder_flow: Q_i [m³/s], (n, 3), into each cylinder's inlet chamber, A_in |v_i| ≥ 0:
        through its metering edge from the supply and through its make-up check.
      bypass_flow: Q_b [m³/s], (n,), pump → tank through the centre passage.
      relief_flow: Q_r [m³/s], (n,), through the relief valve (P_s = P_T + P_r).
      makeup_flow: Q_m,i [m³/s], (n, 3), from tank through each cylinder's anti-cavitation
        check into its inlet chamber (an overrunning load). The pump's balance is
        Q_p = Σ_i Q_i + Q_b + Q_r − Σ_i Q_m,i.
      rod_velocity: v [m/s], (n, 3), positive extending.
    """

    supply_pressure: Vector
    pressure_a: Vector
    pressure_b: Vector
    cylinder_flow: Vector
    bypass_flow: Vector
    relief_flow: Vector
    makeup_flow: Vector
    rod_velocity: Vector


class HydraulicCircuit:
    """Pump, relief valve, open-centre valve and the three cylinders of each simulation, in
    steady state; one `HydraulicParams` per simulation.

    **One cylinder.** The spool sign selects the side: the inlet chamber of area a and the
    outlet of area b (a = A_p, b = A_a extending, s ≥ 0; the reverse retracting), and the
    load opposing the motion f = F (extending) or −F (retracting), F the actuator force,
    positive pushing the rod out. With pressures above tank π = p − P_T, Π = P_s − P_T, the
    opening x and the edge gain c (both edges of a section open alike; c = 0 at a stroke end
    the spool drives into),

        x   = clip((|s| − d)/(1 − d), 0, 1),   c = C_d √(2/ρ) A_m x
        Q_s = c √(Π − π_in)        meter-in edge P → inlet (a load-holding check: Q_s ≥ 0)
        b v = c √π_out             meter-out edge outlet → T, v ≥ 0 the speed
        a v = Q_s + Q_m            Q_m ≥ 0 through the make-up check, open only at π_in = 0
        π_in a − π_out b = f       the force balance (the atmosphere on the rod is at P_T)

    With P_L = f/a (the load pressure) and κ² = a³/(a³ + b³) this has two regimes:

    * both chambers at or above tank, while Π ≥ ν (ν = P_L if P_L ≥ 0, else −P_L (a/b)³):
      with D = max(Π − P_L, 0),  a v = κ c √D,  π_in = P_L + (1 − κ²) D,
      π_out = κ² (b/a)² D,  Q_m = 0. The meter-out edge throttles: κ = 0.84 extending, 0.55
      retracting. D = 0 stalls the cylinder (the check holds the load, π_in = P_L).
    * an overrunning load (P_L < 0) with Π < ν would pull the inlet below tank: its make-up
      check opens and holds it at π_in = 0; the outlet carries the load, π_out = −f/b, the
      meter-out edge alone sets the speed v = c √π_out / b, the supply edge passes
      Q_s = c √Π and the check the rest, Q_m = a v − Q_s ≥ 0. At Π = ν the two agree.

    So no chamber falls below P_T > p_v: the oil never cavitates. With the spool inside its
    overlap (x = 0) the trapped chambers hold the load, the unloaded one at tank (overlap
    leakage drains it): π_A = max(F, 0)/A_p, π_B = max(−F, 0)/A_a. At a stroke end the spool
    drives into, the cylinder takes no flow: π_in = max(Π, P_L), π_out = 0, and the end stop
    bears the difference.

    **The supply.** The bypass sections, A_b z_i with z_i = (1 − x_i)^n, are in series:
    A_eff = A_b (Σ_i z_i⁻²)^(−1/2) and Q_b = C_d A_eff √(2Π/ρ), so any spool at full stroke
    shuts the centre (z_i = 0: z_i⁻² = ∞, A_eff = 0). P_s balances

        Q_p = Q_b + Σ_i Q_s,i + Q_r,   0 < Π ≤ P_r.

    g(Π) = Q_b + Σ Q_s,i − Q_p is non-decreasing and g(0) = −Q_p (at P_s = P_T nothing flows
    from the supply). If g(P_r) < 0, an ideal relief valve (no override) holds Π = P_r and
    passes Q_r = −g(P_r): a cylinder stalled or at its end with the centre shut sends all of
    Q_p over relief. Otherwise g(Π) = 0. An overrunning load thus flows faster, a load above
    P_s stalls its cylinder and a heavier one extends slower; at full stroke the centre is
    shut and the pump a flow source, so retracting is faster by A_p/A_a.

    **Root finding**, row by row of the batch: g is evaluated at the 5 nodes {0, ν_i clipped
    to P_r, P_r}, sorted (a closed cylinder's node changes nothing: its gains are 0); the
    bracket index j is the first node with g ≥ 0 (j = 4: relief). On the bracket [A, B] of
    consecutive nodes with g(A) < 0 ≤ g(B) no cylinder changes regime, and with Π = A + w²
    every term is k₁ √(k₂ + w²), k₂ ≥ 0: convex in w, with a finite slope even for a term
    opening at A. Newton in w starts at the chord's zero, left of the root; its first step
    lands right of the root and the next ones decrease quadratically. A row stops once
    |g| ≤ 10⁻¹³ Q_p (its w is then frozen, so it gives the same P_s whatever the other rows
    do), after 50 iterations at most. Relief rows take A = B = P_r and stay frozen; a row
    that holds NaN comes out NaN without disturbing the others.

    Neglected: tank-line losses, check cracking pressures, leakage, relief override, oil
    compressibility and line dynamics (the flow settles instantly next to the servo; the
    plant lags the force the valve sees).

    Args:
      params: the hydraulic parameters of each simulation, (n,).
      stroke_range: (lower, upper) end of each cylinder's stroke [m], (3, 2).

    Attributes:
      params: the hydraulic parameters of each simulation, (n,).
      n: number of simulations.
      stroke_range: (3, 2) [m].
    """

    def __init__(self, params: Sequence[HydraulicParams], stroke_range: ArrayLike) -> None:
        batch = _batch(params, "HydraulicCircuit")
        self.params = batch
        n = self.n = len(batch)
        self.stroke_range = np.array(stroke_range, dtype=float)
        if self.stroke_range.shape != (3, 2) or not np.all(
                self.stroke_range[:, 0] < self.stroke_range[:, 1]):
            raise ModelError(f"hydraulics: stroke_range must be 3 (lower, upper) pairs with "
                             f"lower < upper [m], got {self.stroke_range.tolist()}")
        lower, upper = self.stroke_range.T
        bypass_gain: list[float] = []
        sides: list[list[list[Vector]]] = []
        for p in batch:
            orifice = p.discharge_coefficient * math.sqrt(2.0 / p.oil_density)
            metering = orifice * p.metering_area
            bypass_gain.append(orifice * p.bypass_area)
            per_side = []
            for a, b, sign, end in ((p.piston_area, p.annulus_area, 1.0, upper),
                                    (p.annulus_area, p.piston_area, -1.0, -lower)):
                kappa2 = a**3 / (a**3 + b**3)
                constants = (sign / a, metering, math.sqrt(kappa2) * metering, 1.0 - kappa2,
                             kappa2 * (b / a) ** 2, -((a / b) ** 3), a / b, -a / b, sign)
                per_side.append([np.full(3, value) for value in constants] + [end])
            sides.append(per_side)
        # Per side, (n, 10, 3), for the extending and the retracting side: σ, C_d √(2/ρ) A_m,
        # κ C_d √(2/ρ) A_m, 1 − κ², κ² (b/a)², −(a/b)³, a/b, −a/b, the direction ±1 and the
        # end of stroke it drives into, signed as the direction (upper, −lower).
        table = np.array(sides)  # (n, side, constant, 3)
        self._extend = table[:, 0].copy()
        self._retract = table[:, 1].copy()
        dead_zone = np.array([p.dead_zone for p in batch])
        self._opening_scale = 1.0 / (1.0 - dead_zone)  # (n, 3)
        self._opening_offset = dead_zone * self._opening_scale
        self._bypass_gain = np.array(bypass_gain)[:, None]  # C_d √(2/ρ) A_b, (n, 1)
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
        pump = np.array([p.pump_flow for p in batch])
        relief = np.array([p.relief_pressure for p in batch])
        self._pump = pump[:, None]  # Q_p [m³/s], (n, 1)
        self._relief = relief[:, None]  # P_r [Pa], (n, 1)
        self._tank = np.array([p.tank_pressure for p in batch])[:, None]  # P_T [Pa], (n, 1)
        self._pump_cell = self._pump[:, :, None].copy()  # (n, 1, 1)

        # Per simulation, by column: the nodes [0, ν (3, sorted), P_r, P_r], g at them
        # [−Q_p, g (4), 0] and the tolerance [10⁻¹³ Q_p (4), ∞, ∞]. Row r of flat[_gather + j]
        # holds (A, B, g(A), g(B), tolerance) of bracket j; j = 4 (relief): A = B = P_r,
        # frozen. Written in place by every solve (the returned state owns its arrays).
        self._table = np.zeros((n, 3, 6))
        self._table[:, 0, 4:] = relief[:, None]
        self._table[:, 1, 0] = -pump
        self._table[:, 2, :4] = (_FLOW_TOLERANCE * pump)[:, None]
        self._table[:, 2, 4:] = np.inf
        self._nodes = self._table[:, 0, 1:4]
        self._at = self._table[:, 0, 1:5, None]  # (n, 4, 1): g is evaluated there
        self._excess = self._table[:, 1, 1:5]
        self._flat = self._table.reshape(-1)
        start = 18 * np.arange(n)
        self._gather = np.stack([start, start + 1, start + 6, start + 7,
                                 start + 12])[:, :, None, None]  # (5, n, 1, 1)
        # Per orifice (3 cylinders, the centre passage): the gain above and below its node,
        # its load pressure (the centre's is 0) and its node (the centre's is −∞: it never
        # changes regime); √(k₂ + w²) and its inverse.
        self._upper_gain = np.zeros((n, 4))
        self._lower_gain = np.zeros((n, 4))
        self._load = np.zeros((n, 4))
        self._node_row = np.full((n, 1, 4), -np.inf)
        self._roots = np.zeros((2, n, 4, 1))

    def solve(self, s: ArrayLike, force: ArrayLike, stroke: ArrayLike) -> CircuitState:
        """Steady state of the circuit of each simulation.

        Args:
          s: spool positions [-], (n, 3), in [−1, 1].
          force: actuator forces F [N], (n, 3), positive pushing the rod out.
          stroke: cylinder strokes [m], (n, 3): at or beyond an end of `stroke_range` a
            cylinder takes no flow into that end.
        """
        s = np.asarray(s, dtype=float)
        force = np.asarray(force, dtype=float)
        stroke = np.asarray(stroke, dtype=float)
        shape = (self.n, 3)
        if s.shape != shape or force.shape != shape or stroke.shape != shape:
            raise ValueError(f"hydraulics: s, force and stroke must have shape {shape}, got "
                             f"{s.shape}, {force.shape} and {stroke.shape}")
        with np.errstate(all="ignore"):  # shut centres divide by 0; frozen rows compute junk
            return self._solve(s, force, stroke)

    def _solve(self, s: Vector, force: Vector, stroke: Vector) -> CircuitState:
        extend = s >= _ZERO
        (sigma, metering, kappa_metering, one_minus, outlet_factor, cavitation_ratio,
         area_ratio, outlet_ratio, direction, end) = np.where(
            extend[:, None, :], self._extend, self._retract).transpose(1, 0, 2)
        opening = np.minimum(
            np.maximum(np.abs(s) * self._opening_scale - self._opening_offset, _ZERO), _ONE)
        closing = _ONE - opening
        centre = closing ** self._exponent
        for rows, power in self._exact_powers:
            np.copyto(centre, power(closing), where=rows)
        inverse = np.reciprocal(centre)
        inverse *= inverse
        # Orifice 3 is the centre passage: C_d √(2/ρ) A_eff in both regimes, P_L = 0.
        upper_gain, lower_gain, load = self._upper_gain, self._lower_gain, self._load
        np.divide(self._bypass_gain,
                  np.sqrt(inverse[:, 0:1] + inverse[:, 1:2] + inverse[:, 2:3]),
                  out=upper_gain[:, 3:])
        lower_gain[:, 3:] = upper_gain[:, 3:]
        # At the end the spool drives into (stroke ≥ upper, or −stroke ≥ −lower), an open
        # valve meters nothing.
        at_end = (stroke * direction >= end) & (opening > _ZERO)
        opening = np.where(at_end, _ZERO, opening)
        gain = metering * opening  # c, (n, 3)
        np.multiply(kappa_metering, opening, out=upper_gain[:, :3])  # κ c, for Π ≥ ν
        np.multiply(sigma, force, out=load[:, :3])  # P_L
        cylinder_load = load[:, :3]
        overrun = cylinder_load < _ZERO
        np.multiply(gain, overrun, out=lower_gain[:, :3])  # c of the make-up regime, Π < ν
        node = np.minimum(np.maximum(cylinder_load, cylinder_load * cavitation_ratio),
                          self._relief)  # ν: P_L, or −P_L (a/b)³ if < 0, at most P_r
        self._nodes[:] = node
        self._nodes.sort(axis=1)
        self._node_row[:, 0, :3] = node

        # g at the nodes (sorted ν, P_r) and the bracket index j of each row.
        at = self._at  # (n, 4, 1)
        flows = np.where(self._node_row < at,
                         upper_gain[:, None, :] * np.sqrt(np.maximum(at - load[:, None, :],
                                                                     _ZERO)),
                         lower_gain[:, None, :] * np.sqrt(at))  # (n, 4 nodes, 4 orifices)
        np.subtract(flows[:, :, 0] + flows[:, :, 1] + flows[:, :, 2] + flows[:, :, 3],
                    self._pump, out=self._excess)
        negative = self._excess < _ZERO
        # The first g ≥ 0; 4 (relief) if g(P_r) < 0.
        j = negative.argmin(axis=1)[:, None, None] + 4 * negative[:, 3:, None]
        a, b, excess_a, excess_b, tolerance = self._flat[self._gather + j]  # (n, 1, 1) each

        # Newton in w on [A, B], Π = A + w² (see the class docstring); (n, 1, 1) per row.
        upper = self._node_row[:, 0] < b[:, 0]  # (n, 4); the centre's node is −∞
        coefficient = np.where(upper, upper_gain, lower_gain)[:, None, :]  # (n, 1, 4)
        offset = np.maximum(a[:, 0] - load * upper, _ZERO)[:, :, None]  # (n, 4, 1)
        w_max = np.sqrt(b - a)
        w = w_max * excess_a / (excess_a - excess_b)  # 0 for relief rows (w_max = 0)
        roots, pump = self._roots, self._pump_cell
        for _ in range(_MAX_NEWTON):
            np.sqrt(offset + w * w, out=roots[0])
            np.reciprocal(roots[0], out=roots[1])
            flow_sums = np.matmul(coefficient, roots)  # g + Q_p, g'/w: (2, n, 1, 1)
            excess = flow_sums[0] - pump
            still = np.abs(excess) > tolerance
            if not np.count_nonzero(still):
                break
            np.copyto(w, np.minimum(w - excess / (w * flow_sums[1]), w_max), where=still)
        supply = np.minimum(a + w * w, b)[:, 0]  # Π, (n, 1)

        # Each cylinder in its regime at Π: flows and chamber pressures. A closed one takes
        # the regime of its load's sign with D = 0: the trapped chambers' convention.
        moving = gain > _ZERO
        regime = (upper[:, :3] & moving) | ~overrun  # both chambers at or above tank
        drop = np.maximum(supply - cylinder_load, _ZERO)  # D
        outlet_overrun = cylinder_load * outlet_ratio  # π_out = −f/b of the make-up regime
        inflow = np.where(regime, upper_gain[:, :3] * np.sqrt(drop),
                          area_ratio * gain * np.sqrt(outlet_overrun))  # a v
        root = np.sqrt(supply)
        metered = np.where(regime, inflow, np.minimum(gain * root, inflow))
        drop *= moving
        inlet = np.where(regime, np.maximum(cylinder_load + one_minus * drop, _ZERO), _ZERO)
        outlet = np.where(regime, outlet_factor * drop, outlet_overrun)
        np.copyto(inlet, np.maximum(supply, cylinder_load), where=at_end)
        np.copyto(outlet, _ZERO, where=at_end)
        bypass_flow = upper_gain[:, 3:] * root
        relief_flow = (self._pump - (metered[:, 0:1] + metered[:, 1:2] + metered[:, 2:3]
                                     + bypass_flow)) * (j[:, 0] == 4)
        tank = self._tank
        return CircuitState(
            (tank + supply).reshape(self.n),
            tank + np.where(extend, inlet, outlet), tank + np.where(extend, outlet, inlet),
            inflow, bypass_flow.reshape(self.n), relief_flow.reshape(self.n) + _ZERO,
            inflow - metered, sigma * inflow)
