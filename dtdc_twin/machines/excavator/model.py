"""Build the excavator MuJoCo model and put it in a consistent configuration.

The arm is a kinematic tree with three cylinder loops closed by equality ``connect``
constraints. A state is consistent when each barrel points at its rod pin, each slide sits at
the stroke that closes its loop, and each ``intvelocity`` actuator state (the integrated
stroke set point) equals that stroke; otherwise the loop or the servo snaps at t = 0.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.errors import ModelError
from dtdc_twin.machines.excavator import names
from dtdc_twin.paths import MODELS_DIR

EXCAVATOR_DIR = MODELS_DIR / "excavator"
SCENE_XML = EXCAVATOR_DIR / "scene.xml"


def build_model(payload_mass: float = 0.0) -> mujoco.MjModel:
    """Compile the scene with a point mass in the bucket.

    payload_mass: payload mass [kg], >= 0; set on the ``payload`` body (a point: zero
        rotational inertia about its centre) by editing the MjSpec before compiling.

    Raises:
        ModelError (a ValueError): if payload_mass is negative or not finite.
    """
    if not (math.isfinite(payload_mass) and payload_mass >= 0.0):
        raise ModelError(f"payload_mass must be finite and >= 0 kg, got {payload_mass}")
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    payload = spec.body(names.PAYLOAD)
    payload.explicitinertial = True
    payload.mass = payload_mass
    payload.inertia = [0.0, 0.0, 0.0]
    return spec.compile()


def set_configuration(m: mujoco.MjModel, d: mujoco.MjData, q: ArrayLike) -> None:
    """Set the hinge angles q and close the cylinder loops; zero velocities; d.act = strokes.

    For cylinder i with base pin A and rod pin B, the barrel pivot turns the barrel x axis
    onto B - A and the slide is set to the stroke s_i = |B - A| - L_min,i. Ends with
    ``mj_forward``, so sensors match the new state. ``d.ctrl`` is left unchanged.

    q: hinge angles (boom, stick, bucket) [rad], (3,).

    Raises:
        ModelError: if a stroke that closes a loop is outside its slide range.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (3,):
        raise ValueError(f"q: shape {q.shape}, expected (3,)")
    d.qpos[:] = 0.0  # qpos0 is home (the joints' ref): start the pivots and slides from 0.
    d.qvel[:] = 0.0
    for name, angle in zip(names.HINGES, q, strict=True):
        d.joint(name).qpos = angle
    mujoco.mj_kinematics(m, d)  # Barrels at pivot 0, rod ends at stroke 0 (length L_min).
    strokes = np.empty(3)
    for i in range(3):
        base_pin = d.site(names.BASE_PINS[i]).xpos
        axis = d.site(names.ROD_PINS[i]).xpos - base_pin
        barrel_x = d.body(names.BARRELS[i]).xmat.reshape(3, 3)[:, 0]
        # Planar angles in x-z, counter-clockwise from +x towards +z (positive about -y).
        pivot = math.atan2(axis[2], axis[0]) - math.atan2(barrel_x[2], barrel_x[0])
        d.joint(names.PIVOTS[i]).qpos = (pivot + math.pi) % (2.0 * math.pi) - math.pi
        length_min = np.linalg.norm(d.site(names.ROD_ENDS[i]).xpos - base_pin)
        strokes[i] = np.linalg.norm(axis) - length_min
        slide = m.joint(names.SLIDES[i])
        lo, hi = slide.range
        if not lo - 1e-9 <= strokes[i] <= hi + 1e-9:
            raise ModelError(
                f"q={q}: {names.SLIDES[i]} stroke {strokes[i]:.5f} m outside [{lo}, {hi}] m"
            )
        d.joint(names.SLIDES[i]).qpos = strokes[i]
    for name, stroke in zip(names.ACTUATORS, strokes, strict=True):
        d.act[m.actuator(name).actadr[0]] = stroke
    mujoco.mj_forward(m, d)


def home_angles(m: mujoco.MjModel) -> np.ndarray:
    """Hinge angles of the ``home`` keyframe [rad], (3,)."""
    key = m.key(names.HOME_KEY)
    return np.array([key.qpos[m.joint(name).qposadr[0]] for name in names.HINGES])


def reset_to_home(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Reset d and set the consistent ``home`` configuration (see `set_configuration`)."""
    mujoco.mj_resetData(m, d)
    set_configuration(m, d, home_angles(m))
