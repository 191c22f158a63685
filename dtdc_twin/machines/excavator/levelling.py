"""What the user of a levelling pass reads: the cutting edge's height and the bucket angle
over the stroke, and the bucket speed on the plateaus and through a reversal.

The windows come from the joystick command r = (V_x, V_z, Ω) alone:

- the stroke: from the first to the last sample with a non-zero command;
- a plateau: a sample whose bucket-speed command (V_x, V_z) is non-zero and has not changed
  for twice as long as the desired dynamics take to settle to 1 % (`settling_samples`):
  once for the reference model, once for the loop behind it;
- a reversal: the samples between two plateaus whose commands point in opposite
  directions (the stop, the crossing of the cylinders' dead zones and the new start).

Speed errors are |(V_x, V_z) − (V_x, V_z)_d| against the reference-model output, as a
fraction of the commanded speed, the largest |(V_x, V_z)| commanded.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from dtdc_twin.reference import LinearReference
from dtdc_twin.trajectory import Trajectory

#: The levelling figures of merit, with their units.
LEVELLING_UNITS = {
    "peak_stroke_height_error": "mm", "rms_stroke_height_error": "mm",
    "peak_stroke_bucket_angle_drift": "deg", "peak_plateau_speed_error": "%",
    "rms_plateau_speed_error": "%",
    "peak_reversal_speed_error": "mm/s", "peak_reversal_speed_error_ratio": "%"}


def settling_samples(reference: LinearReference) -> int:
    """Samples the desired dynamics take to settle to 1 % after a step (at least 1)."""
    rho = float(np.max(np.abs(np.linalg.eigvals(reference.F))))
    return 1 if rho <= 0.0 else max(1, math.ceil(math.log(0.01) / math.log(rho)))


def windows(command: NDArray[np.float64], settle: int
            ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """(stroke, plateau, reversal) masks, (N,) each, of a joystick command (N, 3)."""
    moving = np.any(command != 0.0, axis=1)
    stroke = np.zeros(len(command), dtype=bool)
    if moving.any():
        first, last = np.flatnonzero(moving)[[0, -1]]
        stroke[first:last + 1] = True
    speed = command[:, :2]
    same = np.ones(len(command), dtype=int)  # samples the command has been what it is
    for k in range(1, len(command)):
        same[k] = same[k - 1] + 1 if np.array_equal(speed[k], speed[k - 1]) else 1
    plateau = (same > 2 * settle) & np.any(speed != 0.0, axis=1)
    reversal = np.zeros(len(command), dtype=bool)
    ends = np.flatnonzero(plateau[:-1] & ~plateau[1:])  # the last sample of a plateau
    starts = np.flatnonzero(~plateau[:-1] & plateau[1:]) + 1  # the first of the next
    for end in ends:
        later = starts[starts > end]
        if later.size and float(speed[end] @ speed[later[0]]) < 0.0:
            reversal[end + 1:later[0]] = True
    return stroke, plateau, reversal


def levelling_metrics(trajectory: Trajectory, reference: LinearReference,
                      path: NDArray[np.float64]) -> dict[str, float]:
    """The levelling figures of merit (`LEVELLING_UNITS`) of a run whose commanded path
    error (x, z [m], φ [rad]) per sample is `path`; NaN where their window is empty (no
    stroke, no plateau, no reversal), as a failed run's control figures are."""
    command = trajectory["input"]
    stroke, plateau, reversal = windows(command, settling_samples(reference))
    out = dict.fromkeys(LEVELLING_UNITS, math.nan)
    if stroke.any():
        height = 1e3 * path[stroke, 1]
        out["peak_stroke_height_error"] = float(np.max(np.abs(height)))
        out["rms_stroke_height_error"] = float(np.sqrt(np.mean(height**2)))
        out["peak_stroke_bucket_angle_drift"] = float(np.degrees(np.max(np.abs(
            path[stroke, 2]))))
    commanded = float(np.max(np.hypot(command[:, 0], command[:, 1])))
    error = trajectory["error"]
    speed_error = np.hypot(error[:, 0], error[:, 1])
    if plateau.any():
        out["peak_plateau_speed_error"] = float(100.0 * np.max(speed_error[plateau]) / commanded)
        out["rms_plateau_speed_error"] = float(
            100.0 * np.sqrt(np.mean(speed_error[plateau] ** 2)) / commanded)
    if reversal.any():
        peak = float(np.max(speed_error[reversal]))
        out["peak_reversal_speed_error"] = 1e3 * peak
        out["peak_reversal_speed_error_ratio"] = 100.0 * peak / commanded
    return out
