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


def identify(make_plant: Callable[[int], ExcavatorPlant], period: float, points: int = 41,
             settle: float = 0.3, window: float = 0.1) -> ValveCharacteristic:
    """Γ_i(u) for u on a uniform grid of `points` over [−1, 1], each cylinder in turn: one
    simulation of a batch per (cylinder, command), all run at once.

    Args:
      make_plant: builds n twins at the identification pose (payload, hydraulics).
      period: control period [s]: the command is held per sample, the strokes sampled.
      points: grid size (odd, so that u = 0 is on it).
      settle: time [s] before the velocity is read.
      window: averaging window [s] after `settle`.
    """
    u_grid = np.linspace(-1.0, 1.0, points)
    n_settle, n_window = round(settle / period), max(1, round(window / period))
    plant = make_plant(3 * points)
    commands = np.zeros((3 * points, 3))
    for i in range(3):
        commands[i * points:(i + 1) * points, i] = u_grid
    active = np.ones(3 * points, dtype=bool)
    plant.reset()
    for _ in range(n_settle):
        plant.advance(commands, active)
    start = plant.measure()
    for _ in range(n_window):
        plant.advance(commands, active)
    velocity = (plant.measure() - start) / (n_window * period)
    v = np.stack([velocity[i * points:(i + 1) * points, i] for i in range(3)], axis=1)
    return ValveCharacteristic(u_grid, v)
