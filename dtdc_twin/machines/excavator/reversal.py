"""Where a reversal's bucket-speed spike comes from, read off a run's recorded series.

The bucket's Cartesian velocity is V = J(q) q̇ with q̇_i = L̇_i / B_i(q) (eqs 17–18), so
the part of its error that cylinder i causes is

    c_i = J(q)[:, i] (v_i − v_i,target) / B_i(q),

v_i the cylinder's true velocity and v_i,target its set point through the desired
dynamics; the parts add up to the bucket-speed error but for what the joystick layer's own
set points miss (its damping or speed scaling). q comes from the measured strokes.
"""

from __future__ import annotations

import numpy as np

from dtdc_twin.machines.excavator.crossing import ASKED
from dtdc_twin.machines.excavator.kinematics import (
    ExcavatorGeometry,
    jacobian,
    joint_angles,
    length_jacobian,
    strokes_to_lengths,
)
from dtdc_twin.machines.excavator.levelling import settling_samples, windows
from dtdc_twin.machines.excavator.names import HINGES
from dtdc_twin.reference import LinearReference
from dtdc_twin.trajectory import Trajectory

#: |v| [m/s] below which a cylinder counts as standing.
STANDING = 5e-4


def contributions(trajectory: Trajectory, geometry: ExcavatorGeometry,
                  reference: LinearReference) -> np.ndarray:
    """Each cylinder's part of the bucket-speed error (V_x, V_z) per sample [m/s],
    (N, 2, 3): [k, axis, cylinder]."""
    q = joint_angles(geometry, strokes_to_lengths(geometry, trajectory["measured"]))
    velocity = trajectory["truth/cylinder_velocity"]
    target = reference.simulate(trajectory["controller/setpoint"], velocity[0])
    per_cylinder = jacobian(geometry, q)[:, :2, :] / length_jacobian(geometry, q)[:, None, :]
    out: np.ndarray = per_cylinder * (velocity - target)[:, None, :]
    return out


def spike_breakdown(trajectory: Trajectory, geometry: ExcavatorGeometry,
                    reference: LinearReference) -> dict[str, float]:
    """At the reversal's peak bucket-speed error: its time [s] and size [mm/s], each
    cylinder's part along it [mm/s] (``<cylinder>``: c_i projected on the error), what the
    cylinders do not explain (``rest``), and per cylinder the time [s] it stood while its
    set point asked it to move, over the reversal (``<cylinder>_standing``). Empty without a
    reversal."""
    _, _, reversal = windows(trajectory["input"], settling_samples(reference))
    if not reversal.any():
        return {}
    error = trajectory["error"][:, :2]
    size = np.hypot(error[:, 0], error[:, 1])
    k = int(np.flatnonzero(reversal)[np.argmax(size[reversal])])
    along = error[k] / size[k] if size[k] > 0 else np.zeros(2)
    parts = along @ contributions(trajectory, geometry, reference)[k]
    out = {"time": float(trajectory.t[k]), "error": 1e3 * float(size[k])}
    out |= {c: 1e3 * float(p) for c, p in zip(HINGES, parts, strict=True)}
    out["rest"] = out["error"] - 1e3 * float(parts.sum())
    asked = np.abs(trajectory["controller/setpoint"]) > ASKED
    standing = np.abs(trajectory["truth/cylinder_velocity"]) < STANDING
    T = reference.period
    for i, c in enumerate(HINGES):
        out[f"{c}_standing"] = T * float(np.sum(reversal & asked[:, i] & standing[:, i]))
    return out
