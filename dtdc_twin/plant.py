"""What every plant is: n simulations of one machine, the truth the controller is tested on.

A plant is advanced with its input held (zero-order hold) over one control period; between
samples it integrates its own dynamics (an ODE solver, or MuJoCo's batched `mj_step` for the
MuJoCo machines). Measurements are what the machine's sensors give before sampling noise;
everything else is truth, for metrics and recordings only. Every per-sample array has a
leading axis of the n simulations; simulation i evolves exactly as it would alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]


class Plant(Protocol):
    """Attributes:
      n: the number of simulations.
      period: the control period T [s] the plant is advanced by.
      input_names: the p actuator inputs u.
      sensor_names: the measured channels y (what the controller gets).
      tracked_names: the m quantities the reference model prescribes (truth).
      truth_groups: further true signals worth logging, in named groups: group → channel
        names. The group ``disturbance`` holds what the controller's δ̂ estimates.
      u_min, u_max: the input range, (p,) each (±inf where unbounded); the plant
        saturates inputs beyond it.
      y_min, y_max: the sensors' range, (ny,) each (±inf where unbounded): the measured
        joints' limits for the MuJoCo machines (before noise and quantization).
      model: the MuJoCo model for the recordings' 3D scene, or None.
    """

    n: int
    period: float
    input_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    tracked_names: tuple[str, ...]
    truth_groups: Mapping[str, tuple[str, ...]]
    u_min: Vector
    u_max: Vector
    y_min: Vector
    y_max: Vector
    model: mujoco.MjModel | None

    def reset(self) -> None:
        """Every simulation back to its initial state at t = 0."""

    def measure(self) -> Vector:
        """Sensor outputs now (after any analog filter), (n, len(sensor_names))."""
        ...

    def tracked(self) -> Vector:
        """True value of the tracked quantities, (n, len(tracked_names))."""
        ...

    def truth(self) -> Vector:
        """The further true signals, all groups' channels concatenated in order, (n, ·)."""
        ...

    def body_poses(self) -> Vector | None:
        """Every body's pose, (n, nbody, 7): position [m] then quaternion (w, x, y, z); None
        for a plant without bodies."""
        ...

    def advance(self, u: Vector, active: NDArray[np.bool_]) -> None:
        """Hold u, (n, p), for one period on the simulations where `active` (n,) is True;
        the others stay where they are."""
