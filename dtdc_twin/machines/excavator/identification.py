"""Open-loop identification of the valve characteristic Γ on the twin (paper Fig. 10).

As on the machine: from standstill at a fixed pose, apply a constant command u to one
valve (the others closed), wait for the velocity to settle, and read it from the
displacement sensor alone (differences of sampled strokes). The paper reads the velocity
one sample after the command; the twin's servo lag (40 ms) needs a settling time, so the
velocity is averaged over a window after it (documented deviation).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic
from dtdc_twin.machines.excavator.plant import ExcavatorPlant


def identify(make_plant: Callable[[], ExcavatorPlant], period: float, points: int = 41,
             settle: float = 0.3, window: float = 0.1) -> ValveCharacteristic:
    """Γ_i(u) for u on a uniform grid of `points` over [−1, 1], each cylinder in turn.

    Args:
      make_plant: builds the twin at the identification pose (payload, hydraulics).
      period: control period [s]: the command is held per sample, the strokes sampled.
      points: grid size (odd, so that u = 0 is on it).
      settle: time [s] before the velocity is read.
      window: averaging window [s] after `settle`.
    """
    u_grid = np.linspace(-1.0, 1.0, points)
    n_settle, n_window = round(settle / period), max(1, round(window / period))
    plant = make_plant()
    v = np.zeros((points, 3))
    for i in range(3):
        for j, u in enumerate(u_grid):
            plant.reset()
            command = np.zeros(3)
            command[i] = u
            for _ in range(n_settle):
                plant.advance(command, period)
            start = plant.measure()[i]
            for _ in range(n_window):
                plant.advance(command, period)
            v[j, i] = (plant.measure()[i] - start) / (n_window * period)
    return ValveCharacteristic(u_grid, v)
