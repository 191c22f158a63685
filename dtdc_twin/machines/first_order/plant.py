"""The paper's first-order example plant ẋ = cos(x) + u + d(t) (§1, Figs. 1–2)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dtdc_twin.plant import Vector

#: The input range of the first-order plant: u ∈ [−U_LIMIT, U_LIMIT] (saturated beyond).
U_LIMIT = 1e4


class FirstOrderPlant:
    """ẋ = cos(x) + u + d(t), with an optional first-order sensor low-pass
    τ_f ẏ = x − y before sampling; n simulations from their own x(0).

    Integrated by classical RK4 with steps of at most `max_step`, split at the
    disturbance's breakpoints so that a step in d(t) never falls inside an RK4 step (local
    error O(h⁵) on smooth pieces: with the default h = 5 ms the state differs from a
    0.1 ms solution by < 1e-9, which a test checks).

    The input saturates at ±`U_LIMIT`: an actuator range far beyond what any of the
    paper's runs asks for (|u| ≤ 1.3 for the continuous TDC and DT-TDC at every period
    from 0.01 to 2 s, ≈ 1000 for the naive discretization before it diverges at
    T = 0.01 s), so it never acts in them; it bounds what an agent can apply.

    Args:
      x0: initial state per simulation, (n,).
      period: the control period T [s].
      disturbance: d(t), vectorised callable of time [s]; zero if None.
      breakpoints: times [s] where d(t) jumps.
      max_step: largest RK4 step [s].
      filter_time_constant: τ_f [s] of the sensor low-pass; None for no filter.
    """

    input_names: tuple[str, ...] = ("u",)
    sensor_names: tuple[str, ...] = ("x",)
    tracked_names: tuple[str, ...] = ("x",)
    truth_groups: Mapping[str, tuple[str, ...]] = MappingProxyType({"disturbance": ("d", "h")})
    model = None

    def __init__(self, x0: ArrayLike, period: float,
                 disturbance: Callable[[float], Any] | None, breakpoints: tuple[float, ...],
                 max_step: float, filter_time_constant: float | None) -> None:
        self.x0 = np.asarray(x0, dtype=float).reshape(-1)
        self.n = self.x0.size
        self.period = period
        self.disturbance = disturbance or (lambda t: 0.0)
        self.breakpoints = np.array(sorted(breakpoints), dtype=float)
        self.max_step = max_step
        self.filter_time_constant = filter_time_constant
        self.u_min, self.u_max = np.full(1, -U_LIMIT), np.full(1, U_LIMIT)
        self.y_min, self.y_max = np.full(1, -np.inf), np.full(1, np.inf)
        self.reset()

    def reset(self, start: float = 0.0) -> None:
        self.time = start
        self._piece = (0.0, 0.0)
        self._x, self._y = self.x0.copy(), self.x0.copy()  # state, filtered sensor output

    def _rhs(self, d: float, x: NDArray[np.float64], y: NDArray[np.float64],
             u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64] | float]:
        """(ẋ, ẏ) at the disturbance value d."""
        tau = self.filter_time_constant
        return np.cos(x) + u + d, 0.0 if tau is None else (x - y) / tau

    def advance(self, u: Vector, active: NDArray[np.bool_]) -> None:
        t0, t1 = self.time, self.time + self.period
        inside = self.breakpoints[(self.breakpoints > t0) & (self.breakpoints < t1)]
        edges = [t0, *inside.tolist(), t1]
        u0 = np.clip(u[:, 0], -U_LIMIT, U_LIMIT)
        x, y = self._x, self._y
        for a, b in itertools.pairwise(edges):
            # d(t) is read strictly inside the piece: a step at b belongs to the next one.
            margin = 1e-9 * (b - a)
            self._piece = (a + margin, b - margin)
            steps = max(1, math.ceil((b - a) / self.max_step - 1e-9))
            h = (b - a) / steps
            # d at every RK4 stage of the piece at once: t_i, t_i + h/2, t_i + h
            stages = a + h * (np.arange(steps)[:, None] + np.array([0.0, 0.5, 1.0]))
            d = np.broadcast_to(np.asarray(self.disturbance(
                np.clip(stages, *self._piece)), dtype=float), stages.shape).tolist()
            for i in range(steps):
                d0, d_half, d1 = d[i]
                k1 = self._rhs(d0, x, y, u0)
                k2 = self._rhs(d_half, x + h / 2 * k1[0], y + h / 2 * k1[1], u0)
                k3 = self._rhs(d_half, x + h / 2 * k2[0], y + h / 2 * k2[1], u0)
                k4 = self._rhs(d1, x + h * k3[0], y + h * k3[1], u0)
                x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                y = y + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self._x = np.where(active, x, self._x)
        self._y = np.where(active, y, self._y)
        self.time = t1

    def measure(self) -> Vector:
        return (self._y if self.filter_time_constant is not None else self._x)[:, None].copy()

    def tracked(self) -> Vector:
        return self._x[:, None].copy()

    def truth(self) -> Vector:
        """d(t) and the lumped unknown h = cos(x) + d(t) that the TDC laws estimate."""
        d = float(self.disturbance(self.time))
        return np.stack([np.full(self.n, d), np.cos(self._x) + d], axis=1)

    def body_poses(self) -> Vector | None:
        return None
