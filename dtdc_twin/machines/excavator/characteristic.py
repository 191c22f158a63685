"""The identified static valve characteristic Γ: PWM command → settled cylinder velocity.

This is the controller's design model of the valves (paper eq 16, Fig. 10), measured on the
twin by `dtdc_twin.machines.excavator.identification`, never read from the hydraulic truth model.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dtdc_twin.errors import ModelError, ScenarioError
from dtdc_twin.inputs import read_text
from dtdc_twin.machines.excavator import names
from dtdc_twin.output import atomic_path
from dtdc_twin.paths import MODELS_DIR

Vector = np.ndarray

#: The identification shipped with the model, made by `dtdc-twin identify`.
SHIPPED = MODELS_DIR / "excavator" / "valve_characteristic.csv"

#: |v| below this [m/s] counts as standing still: the dead zone.
STANDSTILL = 1e-4
#: |w| [m/s] over which `inverse` ramps from 0 to the dead zone's edge, so that a loop
#: asking for about nothing does not flip the spool from edge to edge every sample.
RAMP = 5e-4
# the same as (1, 1) arrays, which numpy broadcasts faster than Python floats
_RAMP, _ZERO = np.full((1, 1), RAMP), np.zeros((1, 1))


@dataclass(frozen=True)
class ValveCharacteristic:
    """Γ_i(u) per cylinder, a monotone table over the command grid.

    Attributes:
      u: command grid [-], (M,), increasing from −1 to 1.
      v: settled cylinder velocity [m/s], (M, 3), non-decreasing in u for each cylinder.
    """

    u: Vector
    v: Vector
    _columns: tuple[Vector, ...] = field(init=False, repr=False, compare=False)
    _branches: tuple[tuple[Vector, Vector], ...] = field(init=False, repr=False,
                                                         compare=False)
    _ramp: tuple[Vector, Vector] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.u.ndim != 1 or self.v.shape != (self.u.size, 3) or self.u.size < 3:
            raise ModelError(f"characteristic: u {self.u.shape} and v {self.v.shape} do not "
                             "make a (M,) grid with (M, 3) velocities")
        if np.any(np.diff(self.u) <= 0):
            raise ModelError("characteristic: u must be strictly increasing")
        if not (np.all(np.isfinite(self.v)) and self.u[0] == -1.0 and self.u[-1] == 1.0):
            raise ModelError("characteristic: u must span [-1, 1] and v be finite")
        still = np.abs(self.v) <= STANDSTILL
        if not (np.all(self.v[0] < -STANDSTILL) and np.all(self.v[-1] > STANDSTILL)
                and np.all(still.any(axis=0))):
            raise ModelError("characteristic: each cylinder must retract at u = -1, extend at "
                             "u = +1 and stand still somewhere between (its dead zone)")
        monotone = np.maximum.accumulate(self.v, axis=0)
        for a in (self.u, monotone):
            a.setflags(write=False)
        object.__setattr__(self, "v", monotone)
        zones = self.dead_zone()
        # per cylinder, contiguous copies of the tables np.interp works on: Γ_i's column,
        # and for `inverse` the (v, u) table of the retract branch (u <= u_low) followed by
        # the extend branch (u >= u_high), the dead zone left out. Every v of the retract
        # branch is <= STANDSTILL < RAMP and every v of the extend one >= −STANDSTILL >
        # −RAMP, so on w >= RAMP (w <= −RAMP) the joined table interpolates exactly as the
        # extend (retract) branch alone: np.interp takes the last knot <= w.
        columns = tuple(np.ascontiguousarray(monotone[:, i]) for i in range(3))
        branches = tuple(
            (np.concatenate([monotone[self.u <= low, i], monotone[self.u >= high, i]]),
             np.concatenate([self.u[self.u <= low], self.u[self.u >= high]]))
            for i, (low, high) in enumerate(zones))
        for a in (*columns, *(t for pair in branches for t in pair)):
            a.setflags(write=False)
        object.__setattr__(self, "_columns", columns)
        object.__setattr__(self, "_branches", branches)
        # the ramp's end points, u = zone edge at w = ±RAMP, (1, 3) each
        object.__setattr__(self, "_ramp", (zones[None, :, 1].copy(), -zones[None, :, 0]))

    @property
    def v_min(self) -> Vector:
        """Γ(−1) per cylinder [m/s], (3,): the fastest retraction."""
        return self.v[0].copy()

    @property
    def v_max(self) -> Vector:
        """Γ(1) per cylinder [m/s], (3,): the fastest extension."""
        return self.v[-1].copy()

    def dead_zone(self) -> Vector:
        """(u_low, u_high) per cylinder, (3, 2): commands between them leave it standing."""
        out = np.empty((3, 2))
        for i in range(3):
            still = np.abs(self.v[:, i]) <= STANDSTILL
            out[i] = self.u[still].min(), self.u[still].max()
        return out

    def __call__(self, u: Vector) -> Vector:
        """Γ(u) [m/s], (n, 3), for commands u [-], (n, 3)."""
        out = np.empty(u.shape)
        for i, column in enumerate(self._columns):
            out[:, i] = np.interp(u[:, i], self.u, column)
        return out

    def inverse(self, w: Vector) -> Vector:
        """A command u with Γ(u) = w, (n, 3), for velocities w [m/s], (n, 3), across the
        dead zone: a w ≥ RAMP starts at the dead zone's upper edge, a w ≤ −RAMP at its lower
        edge; in between u ramps linearly through 0 (Γ = 0 there); beyond the table's range
        it saturates at ±1. NaN gives NaN."""
        branch = np.empty(w.shape)
        for i, (v, u) in enumerate(self._branches):
            branch[:, i] = np.interp(w[:, i], v, u)
        on_ramp = np.abs(w) < _RAMP
        if not on_ramp.any():
            return branch
        high, minus_low = self._ramp
        ramp = np.where(w > _ZERO, high, minus_low) * w / _RAMP
        out: Vector = np.where(on_ramp, ramp, branch)
        return out

    def save(self, path: str | Path) -> None:
        with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["u", *(f"v_{c}" for c in names.HINGES)])
            for u, v in zip(self.u, self.v, strict=True):
                writer.writerow([f"{u:.6g}", *(f"{x:.9g}" for x in v)])

    @classmethod
    def load(cls, path: str | Path) -> ValveCharacteristic:
        """Read a table written by `save` (a regular UTF-8 file, read by
        `dtdc_twin.inputs.read_text`)."""
        try:
            text = read_text(path)
        except ScenarioError as exc:
            raise ModelError(str(exc)) from None
        try:
            rows = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
        except ValueError as exc:
            raise ModelError(f"{path}: not a valve characteristic table "
                             f"({' '.join(str(exc).split())})") from None
        if rows.shape[1] != 4:
            raise ModelError(f"{path}: expected 4 columns (u, v_boom, v_stick, v_bucket)")
        return cls(rows[:, 0].copy(), rows[:, 1:].copy())
