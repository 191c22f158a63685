"""What every plant is: the truth the controller is tested against.

A plant is advanced with its input held (zero-order hold) over one control period; between
samples it integrates its own dynamics (an ODE solver, or `mj_step(m, d, nstep)` for the
MuJoCo models). Measurements are what the machine's sensors give before sampling noise;
everything else is truth, for metrics and recordings only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

Vector = NDArray[np.float64]


class Plant(Protocol):
    """Attributes:
      input_names: the p actuator inputs u.
      sensor_names: the measured channels y (what the controller gets).
      tracked_names: the m quantities the reference model prescribes (truth).
      truth_groups: further true signals worth logging, in named groups: group → channel
        names. The group ``disturbance`` holds what the controller's δ̂ estimates.
      u_min, u_max: the input range, (len(input_names),) each (±inf where unbounded); the
        plant saturates inputs beyond it.
      time: current simulated time [s].
    """

    input_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    tracked_names: tuple[str, ...]
    truth_groups: Mapping[str, tuple[str, ...]]
    u_min: Vector
    u_max: Vector
    time: float

    def reset(self) -> None:
        """Back to the scenario's initial state at t = 0."""

    def measure(self) -> Vector:
        """Sensor outputs at the current time (after any analog filter), (len(sensor_names),)."""
        ...

    def tracked(self) -> Vector:
        """True value of the tracked quantities, (len(tracked_names),)."""
        ...

    def truth(self) -> Vector:
        """The further true signals, all groups' channels concatenated in order."""
        ...

    def advance(self, u: Vector, duration: float) -> None:
        """Hold u, (len(input_names),), for `duration` [s]."""
