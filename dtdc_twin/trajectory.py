"""The result of a run: one immutable object that metrics, plots and recordings consume."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from dtdc_twin.reference import LinearReference


@dataclass(frozen=True)
class Series:
    """A sampled multi-channel signal: `values` (N, len(channels)); `units`: the SI unit of
    each channel (``-`` dimensionless; () where unknown)."""

    channels: tuple[str, ...]
    values: NDArray[np.float64]
    units: tuple[str, ...] = ()


@dataclass(frozen=True)
class Trajectory:
    """A run, sample by sample.

    Attributes:
      t: sample times t_k = k·T [s], (N,).
      series: name → Series, each with N rows. Always present: ``measured`` (what the
        controller got), ``tracked`` (truth), ``input`` (the reference input r, e.g. the
        joystick), ``desired`` (reference-model output), ``error``
        (tracked − desired), ``control`` (u(k), held over [t_k, t_k+1)), ``truth/<group>``; plus
        ``controller/<name>`` diagnostics and plant extras.
      status: ``converged``, ``completed``, ``diverged`` (the error left its bound) or
        ``failed`` (the controller raised, or returned a wrong or non-finite control).
      diverged_at: time [s] the run was stopped, if it diverged or failed.
      reason: why it was stopped (an error beyond the bound; what the controller did and
        at which sample), or "".
      wall_time: wall-clock time of the simulation loop [s]; for a run of a batch, the
        batch's loop time divided by its number of simulations.
      body_poses: for MuJoCo plants, every body's pose per sample, (N, nbody, 7):
        position [m] then quaternion (w, x, y, z); None otherwise.
      metrics: the plant's own figures of merit (e.g. the excavator's path errors).
    """

    t: NDArray[np.float64]
    series: Mapping[str, Series]
    status: str
    diverged_at: float | None
    wall_time: float
    reason: str = ""
    body_poses: NDArray[np.float64] | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        return self.series[name].values

    @property
    def status_text(self) -> str:
        """The status as printed: ``diverged at t = 1.234 s`` for a diverged run,
        ``failed at t = 1.234 s: <reason>`` for a run its controller failed."""
        if self.status == "failed" and self.diverged_at is not None:
            return f"failed at t = {self.diverged_at:.3f} s: {self.reason}"
        if self.diverged_at is not None:
            return f"diverged at t = {self.diverged_at:.3f} s"
        return self.status


#: A machine's own analysis of a finished run: (trajectory, the reference at its period) →
#: (figures of merit by name, derived series by name).
Analysis = Callable[[Trajectory, "LinearReference"], tuple[dict[str, float], dict[str, Series]]]
