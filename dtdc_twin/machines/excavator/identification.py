"""Open-loop identification of the valve characteristic Γ on the twin (paper Fig. 10).

As on the machine: from standstill at a fixed pose, apply a constant command u to one
valve (the others closed), wait for the velocity to settle, and read it from the
displacement sensor alone (differences of sampled strokes). The paper reads the velocity
one sample after the command; the twin's servo lag (40 ms) needs a settling time, so the
velocity is averaged over a window after it (documented deviation). `identify_from_logs`
does the same on logs of a machine.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from dtdc_twin.calibration.logs import LogError, MachineLog
from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator import names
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


def identify_from_logs(logs: Sequence[MachineLog], settle: float = 0.3,
                       window: float = 0.1) -> ValveCharacteristic:
    """Γ_i(u) from logs of a machine (or the twin), the paper's procedure on recorded data:
    every stretch where one valve's command is held (the others closed) for at least
    `settle` + `window` seconds gives the velocity of its cylinder over the last `window`
    of the hold: the least-squares slope of the strokes, zero when it is within three of
    its standard deviations (from the fit's residuals: the sensor noise) of zero, so that a
    noisy log still shows the dead zone. Repeated levels are averaged, u = 0 stands still;
    the grid is every level held, and each valve's table is interpolated onto it between
    its own levels, which must include −1 and +1.

    Args:
      logs: excavator logs (`dtdc_twin.calibration.logs`), one period.
      settle: time [s] after a command change before the velocity is read.
      window: averaging window [s] at the end of the hold.
    """
    period = logs[0].period
    n_settle, n_window = round(settle / period), max(1, round(window / period))
    levels: list[dict[float, list[float]]] = [{0.0: [0.0]} for _ in range(3)]
    for log in logs:
        u, y = log.u, log.y
        change = np.flatnonzero(np.any(np.diff(u, axis=0) != 0.0, axis=1)) + 1
        starts = [0, *change.tolist()]
        stops = [*change.tolist(), log.n_samples - 1]
        for a, b in zip(starts, stops, strict=True):
            moving = np.flatnonzero(u[a] != 0.0)
            if moving.size != 1 or b - a < n_settle + n_window:
                continue
            i = int(moving[0])
            levels[i].setdefault(round(float(u[a, i]), 9), []).append(
                _slope(y[b - n_window:b + 1, i], period))
    sources = ", ".join(log.source for log in logs)
    for i, table in enumerate(levels):
        for end in (-1.0, 1.0):
            if end not in table:
                raise LogError(sources, f"u_{names.HINGES[i]}", f"no command {end:+g} held "
                               f"for {settle:g} + {window:g} s with the other valves closed "
                               "(needed: both ends of the characteristic; see `dtdc-twin "
                               "excite --design steps`)")
    grid = np.array(sorted({u for table in levels for u in table}))
    v = np.empty((grid.size, 3))
    for i, table in enumerate(levels):
        u_i = np.array(sorted(table))
        v_i = np.array([np.mean(table[x]) for x in u_i])
        v[:, i] = np.interp(grid, u_i, v_i)
    try:
        return ValveCharacteristic(grid, v)
    except (ModelError, ValueError) as exc:
        raise LogError(sources, "", f"these logs do not give a valve characteristic: "
                       f"{exc}") from None


def _slope(strokes: np.ndarray, period: float) -> float:
    """The least-squares velocity [m/s] of strokes sampled at `period`, 0 if it is within
    3 σ of 0 (σ from the residuals; exact for a noise-free, quantization-free log)."""
    t = np.arange(strokes.size) * period
    t = t - t.mean()
    slope = float(np.dot(t, strokes - strokes.mean()) / np.dot(t, t))
    if strokes.size > 2:
        residual = strokes - strokes.mean() - slope * t
        sigma = float(np.sqrt(np.dot(residual, residual) / (strokes.size - 2) / np.dot(t, t)))
        if abs(slope) <= 3.0 * sigma:
            return 0.0
    return slope
