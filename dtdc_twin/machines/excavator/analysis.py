"""The excavator's figures of merit and path series, computed from the truth of a run."""

from __future__ import annotations

import numpy as np

from dtdc_twin.machines.excavator import names
from dtdc_twin.reference import LinearReference
from dtdc_twin.trajectory import Series, Trajectory

#: The figures of merit `excavator_analysis` gives, with their units.
METRIC_UNITS = {
    "peak_path_error": "m", "peak_levelling_error": "m", "peak_bucket_angle_drift": "rad",
    "peak_loop_violation": "m", **{f"rms_velocity_error_{c}": "m/s" for c in names.HINGES}}


def excavator_analysis(trajectory: Trajectory, reference: LinearReference
                       ) -> tuple[dict[str, float], dict[str, Series]]:
    """The excavator's figures of merit and path series, from the truth.

    - the bucket path against the commanded one, tip(0) + Σ T·v_d (v_d the desired
      Cartesian velocity): the peak distance in the arm plane, the peak vertical deviation
      (the levelling error of a horizontal stroke) and the bucket-angle drift [rad];
    - per cylinder, the RMS of the true velocity against the joystick set points passed
      through the desired velocity dynamics [m/s];
    - the peak loop-closure violation [m].

    Series: ``path/tip`` and ``path/commanded`` (x, z [m]), ``path/error`` (x, z [m],
    φ [rad]).
    """
    T = reference.period
    tip, desired = trajectory["truth/tip"], trajectory["desired"]
    commanded = tip[0] + np.vstack([np.zeros((1, 3)), np.cumsum(desired[:-1], axis=0) * T])
    path = tip - commanded
    series = {"path/tip": Series(("x", "z"), tip[:, :2], ("m", "m")),
              "path/commanded": Series(("x", "z"), commanded[:, :2], ("m", "m")),
              "path/error": Series(("x", "z", "phi"), path, ("m", "m", "rad"))}
    out = {
        "peak_path_error": float(np.max(np.hypot(path[:, 0], path[:, 1]))),
        "peak_levelling_error": float(np.max(np.abs(path[:, 1]))),
        "peak_bucket_angle_drift": float(np.max(np.abs(path[:, 2]))),
        "peak_loop_violation": float(np.max(trajectory["truth/constraint"])),
    }
    if "controller/setpoint" in trajectory.series:
        velocity = trajectory["truth/cylinder_velocity"]
        target = reference.simulate(trajectory["controller/setpoint"], velocity[0])
        rms = np.sqrt(np.mean((velocity - target) ** 2, axis=0))
        out |= {f"rms_velocity_error_{c}": float(e) for c, e in zip(names.HINGES, rms,
                                                                    strict=True)}
    return out, series
