"""The excavator's hydraulics: the truth the controller never sees (the paper's unknown dynamics).

Signal path, per cylinder i ∈ (boom, stick, bucket), all numpy over the 3 cylinders:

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
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.errors import ModelError
from dtdc_twin.plant import Vector

#: Newton iterations at most; the iteration is monotone and typically stops after 1–4.
_MAX_NEWTON = 50
#: Newton stops once the flow residual is below this fraction of the pump flow.
_FLOW_TOLERANCE = 1e-10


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
    """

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


class ServoBank:
    """The three valve servos: a rate-limited first-order lag from command u to spool s,

        ṡ = sat_r((u − s)/τ),   sat_r(z) = min(max(z, −r), r),   u clipped to [−1, 1],

    integrated exactly for u held over dt: while |u − s| > r·τ the servo slews at r, then
    the error decays as exp(−t/τ), never faster than r. Servo backlash is neglected.

    Attributes:
      position: spool positions s [-], (3,).
    """

    def __init__(self, params: HydraulicParams) -> None:
        self.time_constant = params.servo_time_constant
        self.rate_limit = params.servo_rate_limit
        self.reset()

    def reset(self) -> None:
        """Centre the spools."""
        self.position: Vector = np.zeros(3)

    def advance(self, u: ArrayLike, dt: float) -> Vector:
        """Hold the command over dt and return the new spool positions.

        Args:
          u: normalised PWM commands [-], (3,).
          dt: duration [s], ≥ 0.
        Returns:
          s: spool positions at the end [-], (3,).
        """
        if dt < 0.0:
            raise ValueError(f"servo: dt must be non-negative, got {dt}")
        tau, rate = self.time_constant, self.rate_limit
        target = np.minimum(np.maximum(np.asarray(u, dtype=float), -1.0), 1.0)
        error = target - self.position
        slew_time = np.minimum(np.maximum((np.abs(error) - rate * tau) / rate, 0.0), dt)
        error = (error - np.sign(error) * rate * slew_time) * np.exp((slew_time - dt) / tau)
        self.position = target - error
        return self.position.copy()


class CircuitState(NamedTuple):
    """One solution of the circuit, for the actuators and the logs.

    Attributes:
      supply_pressure: P_s [Pa], pump outlet.
      load_pressure: P_L [Pa], (3,), of the side the spool sign selects (A for s ≥ 0).
      metering_flow: Q [m³/s], (3,), into each cylinder, ≥ 0.
      bypass_flow: Q_b [m³/s], pump → tank through the centre passage.
      relief_flow: Q_r [m³/s], through the relief valve (P_s = P_r).
      makeup_flow: Q_m [m³/s], drawn from tank by overrunning loads (P_s = 0).
      rod_velocity: v [m/s], (3,), positive extending.
    """

    supply_pressure: float
    load_pressure: Vector
    metering_flow: Vector
    bypass_flow: float
    relief_flow: float
    makeup_flow: float
    rod_velocity: Vector


class HydraulicCircuit:
    """Pump, relief valve, open-centre valve and the three cylinders, in steady state.

    Per cylinder i, with metering opening x_i and the side selected by the spool sign:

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
    stroke shuts the centre. It is handled as a fourth orifice, to tank (P_L = 0). P_s balances

        Q_p = Q_b + Σ_i Q_i + Q_r − Q_m,   0 ≤ P_s ≤ P_r.

    g(P) = Q_b + Σ Q_i − Q_p is non-decreasing in P. If g(P_r) < 0 an ideal relief valve
    (no override) holds P_s = P_r and passes Q_r = −g(P_r); if g(0) ≥ 0, overrunning loads
    (P_L < 0) draw more than the pump and anti-cavitation checks feed Q_m = g(0) from tank
    at P_s = 0; otherwise g(P_s) = 0. An overrunning load thus flows faster, a load above
    P_s stalls its cylinder and a heavier one extends slower; at full stroke the centre is
    shut and the pump a flow source, so retracting is faster by A_p/A_a.

    Root finding: g is evaluated at the nodes {P_r} ∪ {P_L of the open orifices} clipped to
    [0, P_r]. On the bracket [a, b] of consecutive nodes with g(a) < 0 ≤ g(b) no orifice
    opens, and with P = a + w² every term is c √(k + w²), k ≥ 0: convex in w, with a finite
    slope even for a term opening at a. Newton in w starts at the chord's zero, left of the
    root; its first step lands right of the root and the next ones decrease quadratically.

    Neglected: tank-line losses (tank at 0 Pa), leakage, relief override,
    oil compressibility and line dynamics (the flow settles instantly next to the servo).
    """

    def __init__(self, params: HydraulicParams) -> None:
        self.params = params
        orifice = params.discharge_coefficient * math.sqrt(2.0 / params.oil_density)
        self._metering_gain = orifice * params.metering_area
        self._bypass_gain = orifice * params.bypass_area
        dead_zone = np.array(params.dead_zone)
        self._opening_scale = 1.0 / (1.0 - dead_zone)
        self._opening_offset = dead_zone * self._opening_scale
        self._extend_inverse_area = 1.0 / params.piston_area
        self._retract_inverse_area = -1.0 / params.annulus_area
        cubes = params.piston_area**3 + params.annulus_area**3
        self._extend_meter_out = math.sqrt(params.piston_area**3 / cubes)
        self._retract_meter_out = math.sqrt(params.annulus_area**3 / cubes)

    def solve(self, s: ArrayLike, force: ArrayLike) -> CircuitState:
        """Steady state of the circuit.

        Args:
          s: spool positions [-], (3,), in [−1, 1].
          force: actuator forces F [N], (3,), positive pushing the rod out.
        """
        s = np.asarray(s, dtype=float)
        opening = np.minimum(
            np.maximum(np.abs(s) * self._opening_scale - self._opening_offset, 0.0), 1.0)
        inverse_area = np.where(s >= 0.0, self._extend_inverse_area, self._retract_inverse_area)
        centre = (1.0 - opening) ** self.params.bypass_exponent
        if centre.min() > 0.0:
            inverse_centre = 1.0 / centre
            bypass_gain = self._bypass_gain / math.sqrt(float(inverse_centre @ inverse_centre))
        else:
            bypass_gain = 0.0
        # Orifices 0–2 meter into the cylinders, orifice 3 is the centre passage.
        meter_out = np.where(s >= 0.0, self._extend_meter_out, self._retract_meter_out)
        gain = np.concatenate((self._metering_gain * meter_out * opening, (bypass_gain,)))
        p_load = np.concatenate((inverse_area * np.asarray(force, dtype=float), (0.0,)))

        q_pump, p_relief = self.params.pump_flow, self.params.relief_pressure
        nodes = np.concatenate(
            (np.minimum(np.maximum(p_load, 0.0), p_relief) * (gain > 0.0), (p_relief,)))
        nodes.sort()
        excess = np.sqrt(np.maximum(nodes[:, None] - p_load, 0.0)) @ gain - q_pump
        j = int(excess.searchsorted(0.0))
        if j == 0:
            p_supply = 0.0
        elif j == nodes.size:
            p_supply = p_relief
        else:
            p_supply = self._bracketed_root(float(nodes[j - 1]), float(nodes[j]),
                                            float(excess[j - 1]), float(excess[j]),
                                            p_load, gain)

        flow = gain * np.sqrt(np.maximum(p_supply - p_load, 0.0))
        imbalance = q_pump - sum(flow.tolist())
        return CircuitState(
            supply_pressure=p_supply,
            load_pressure=p_load[:3],
            metering_flow=flow[:3],
            bypass_flow=float(flow[3]),
            relief_flow=imbalance if j == nodes.size else 0.0,
            makeup_flow=-imbalance if j == 0 else 0.0,
            rod_velocity=inverse_area * flow[:3],
        )

    def _bracketed_root(self, a: float, b: float, excess_a: float, excess_b: float,
                        p_load: Vector, gain: Vector) -> float:
        """P_s [Pa] in [a, b], where g(a) = excess_a < 0 ≤ excess_b = g(b) [m³/s];
        p_load, gain: (4,), orifice 3 the centre passage. See the class docstring."""
        q_pump = self.params.pump_flow
        coefficient = gain * (p_load < b)
        offset = np.maximum(a - p_load, 0.0)
        w_max = math.sqrt(b - a)
        w = w_max * excess_a / (excess_a - excess_b)
        for _ in range(_MAX_NEWTON):
            root = np.sqrt(offset + w * w)
            excess = float(coefficient @ root) - q_pump
            if abs(excess) <= _FLOW_TOLERANCE * q_pump:
                break
            w = min(w - excess / (w * float(coefficient @ (1.0 / root))), w_max)
        return min(a + w * w, b)
