"""Scalar figures of merit of a run, computed from the truth in a `Trajectory`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from dtdc_twin.config import MetricsConfig
from dtdc_twin.simulation import final_error
from dtdc_twin.trajectory import Trajectory


@dataclass(frozen=True)
class Summary:
    """What `dtdc-twin run` prints. Errors are of the tracked quantities against the
    reference-model output, max-norm over channels for peaks, all channels pooled for RMS.

    Attributes:
      status: ``converged``, ``completed`` or ``diverged at t = … s``.
      peak_error, rms_error: over the whole run.
      peak_error_after, rms_error_after: for t ≥ the scenario's transient time.
      final_error: max |e| over the final window.
      control_rms, control_peak: control effort, RMS and max |u| (pooled over inputs),
        over the samples whose control is finite.
      sim_time, wall_time [s], real_time_factor: simulated / wall-clock time.
      extras: the plant's own metrics (`Trajectory.metrics`).
    """

    status: str
    peak_error: float
    rms_error: float
    peak_error_after: float
    rms_error_after: float
    final_error: float
    control_rms: float
    control_peak: float
    sim_time: float
    wall_time: float
    real_time_factor: float
    extras: Mapping[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, float | str]:
        """Every field, the extras flattened in."""
        out: dict[str, float | str] = {k: v for k, v in asdict(self).items() if k != "extras"}
        return out | dict(self.extras)


def summarize(trajectory: Trajectory, config: MetricsConfig) -> Summary:
    t, e, u = trajectory.t, trajectory["error"], trajectory["control"]
    u = u[np.all(np.isfinite(u), axis=1)]  # a failed run has no control at its last sample
    after = e[t >= config.transient - 1e-12]
    if after.size == 0:
        after = e[-1:]
    sim_time = float(t[-1])
    wall = trajectory.wall_time
    return Summary(
        status=trajectory.status_text,
        peak_error=float(np.max(np.abs(e))),
        rms_error=float(np.sqrt(np.mean(e**2))),
        peak_error_after=float(np.max(np.abs(after))),
        rms_error_after=float(np.sqrt(np.mean(after**2))),
        final_error=final_error(trajectory, config.final_window),
        control_rms=float(np.sqrt(np.mean(u**2))) if u.size else math.nan,
        control_peak=float(np.max(np.abs(u))) if u.size else math.nan,
        sim_time=sim_time,
        wall_time=wall,
        real_time_factor=sim_time / wall if wall > 0 else float("inf"),
        extras=dict(trajectory.metrics),
    )
