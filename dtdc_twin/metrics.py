"""Figures of merit of a run, each in one unit, computed from the truth in a `Trajectory`.

No figure mixes channels of different units: the tracking error is judged channel by channel
of the tracked quantities (and over the machine's `error_norms`, groups of channels of one
unit), the control effort input by input. Names (``c`` a tracked channel or error norm, ``p``
an input):

- ``peak_error_<c>``, ``rms_error_<c>``: max and RMS of |e| over the run;
- ``peak_error_after_<c>``, ``rms_error_after_<c>``: the same for t ≥ ``metrics.transient``;
- ``final_error_<c>``: max |e| over the final window (what ``converged`` is judged on);
- ``control_peak_<p>``, ``control_rms_<p>``: max |u| and RMS of u;
- the machine's own figures (`MachineSpec.metric_units`);
- ``sim_time``, ``wall_time`` [s] and ``real_time_factor`` [-].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from dtdc_twin.config import MetricsConfig
from dtdc_twin.errors import DtdcError
from dtdc_twin.machines.spec import MachineSpec
from dtdc_twin.simulation import final_error
from dtdc_twin.trajectory import Trajectory
from dtdc_twin.units import DIMENSIONLESS

#: The error figures of each tracked channel or error norm: prefix of their names.
ERROR_FIGURES = ("peak_error", "rms_error", "peak_error_after", "rms_error_after",
                 "final_error")
#: The control-effort figures of each input.
CONTROL_FIGURES = ("control_peak", "control_rms")
#: Figures of every run that are not about a channel, with their units.
RUN_FIGURES = {"sim_time": "s", "wall_time": "s", "real_time_factor": DIMENSIONLESS}


@dataclass(frozen=True)
class Summary:
    """What `dtdc-twin run` prints: the status and every figure of merit with its unit.

    Attributes:
      status: ``converged``, ``completed`` or ``diverged at t = … s``.
      values: figure name → value, in the order of `figure_units` (the module docstring
        names them).
      units: figure name → its unit (every figure has exactly one).
      headline: the machine's headline figures (`MachineSpec.headline`).
    """

    status: str
    values: Mapping[str, float]
    units: Mapping[str, str]
    headline: tuple[str, ...] = field(default=())

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def as_dict(self) -> dict[str, float | str]:
        """``status``, then every figure."""
        return {"status": self.status, **self.values}


def figure_units(spec: MachineSpec) -> dict[str, str]:
    """Every figure a run of this machine has, name → unit, in printing order."""
    units = spec.units
    channels = {**units.tracked, **{name: units.tracked[group[0]]
                                    for name, group in spec.error_norms.items()}}
    out = {f"{figure}_{c}": unit for c, unit in channels.items() for figure in ERROR_FIGURES}
    out |= {f"{figure}_{p}": unit for p, unit in units.inputs.items()
            for figure in CONTROL_FIGURES}
    return out | dict(spec.metric_units) | RUN_FIGURES


def summarize(trajectory: Trajectory, config: MetricsConfig, spec: MachineSpec) -> Summary:
    """The figures of a run of `spec`'s machine judged by `config`."""
    t, e, u = trajectory.t, trajectory["error"], trajectory["control"]
    u = u[np.all(np.isfinite(u), axis=1)]  # a failed run has no control at its last sample
    tracked = trajectory.series["error"].channels
    norms = [np.hypot.reduce(e[:, [tracked.index(c) for c in group]], axis=1)[:, None]
             for group in spec.error_norms.values()]
    e = np.abs(np.concatenate([e, *norms], axis=1))
    names = [*tracked, *spec.error_norms]
    after = e[t >= config.transient - 1e-12]
    if after.size == 0:
        after = e[-1:]
    final = final_error(trajectory, config.final_window)
    final = np.concatenate([final, [float(np.max(n[t >= t[-1] - config.final_window + 1e-12]))
                                    for n in norms]])
    per_channel = {"peak_error": e.max(axis=0), "rms_error": np.sqrt(np.mean(e**2, axis=0)),
                   "peak_error_after": after.max(axis=0),
                   "rms_error_after": np.sqrt(np.mean(after**2, axis=0)),
                   "final_error": final}
    values = {f"{figure}_{c}": float(per_channel[figure][i])
              for i, c in enumerate(names) for figure in ERROR_FIGURES}
    inputs = trajectory.series["control"].channels
    effort = {"control_peak": np.max(np.abs(u), axis=0) if len(u) else np.full(len(inputs),
                                                                                  math.nan),
              "control_rms": np.sqrt(np.mean(u**2, axis=0)) if len(u) else np.full(
                  len(inputs), math.nan)}
    values |= {f"{figure}_{p}": float(effort[figure][i])
               for i, p in enumerate(inputs) for figure in CONTROL_FIGURES}
    values |= dict(trajectory.metrics)
    sim_time, wall = float(t[-1]), trajectory.wall_time
    values |= {"sim_time": sim_time, "wall_time": wall,
               "real_time_factor": sim_time / wall if wall > 0 else float("inf")}
    units = figure_units(spec)
    unknown = set(values) - set(units)
    if unknown:
        raise DtdcError(f"{spec.kind}: figures without a unit: {', '.join(sorted(unknown))} "
                        "(declare them in the machine's metric_units)")
    return Summary(trajectory.status_text, {k: values[k] for k in units if k in values},
                   {k: units[k] for k in units if k in values}, spec.headline)
