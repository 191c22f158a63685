"""Build the excavator MuJoCo model and put it in a consistent configuration.

The arm is a kinematic tree with three cylinder loops closed by equality ``connect``
constraints. A state is consistent when each barrel points at its rod pin, each slide sits at
the stroke that closes its loop, and each ``intvelocity`` actuator state (the integrated
stroke set point) equals that stroke; otherwise the loop or the servo snaps at t = 0. A
state at rest is in equilibrium when, in addition, each servo already carries the cylinder
force of the static balance (`start_at_rest`); otherwise the arm settles under its load
in the first few steps.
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
#: `start_at_rest`: Newton iterations at most, the qacc [m/s², rad/s²] it stops below, and
#: the finite-difference step [m, rad].
_SETTLE_ITERATIONS = 8
_SETTLE_TOLERANCE = 1e-9
_SETTLE_STEP = 1e-8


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


def static_cylinder_forces(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """The cylinder forces F [N], (3,), positive pushing, that hold d's configuration at
    rest, from the static balance of the closed loops (after ``mj_forward``):

        Σ_i F_i e_slide,i + J_cᵀ λ = qfrc_bias − qfrc_passive,

    J_c the (9, nv) Jacobian of the three loop closures (rod end minus rod pin), λ their
    forces; solved by least squares (the planar arm leaves the out-of-plane rows empty).

    Raises:
        ModelError: if no such forces exist (the configuration is not a closed arm).
    """
    jacobian = np.zeros((3, m.nv))
    rows = []
    for end, pin in zip(names.ROD_ENDS, names.ROD_PINS, strict=True):
        mujoco.mj_jacSite(m, d, jacobian, None, m.site(end).id)
        closure = jacobian.copy()
        mujoco.mj_jacSite(m, d, jacobian, None, m.site(pin).id)
        rows.append(closure - jacobian)
    slides = np.zeros((m.nv, 3))
    for i, name in enumerate(names.ACTUATORS):
        actuator = m.actuator(name)
        slides[m.jnt_dofadr[actuator.trnid[0]], i] = actuator.gear[0]
    matrix = np.hstack([slides, np.vstack(rows).T])
    rhs = d.qfrc_bias - d.qfrc_passive
    solution, *_ = np.linalg.lstsq(matrix, rhs, rcond=None)
    if np.abs(matrix @ solution - rhs).max() > 1e-9 * (1.0 + np.abs(rhs).max()):
        raise ModelError("no cylinder forces hold this configuration at rest")
    return np.asarray(solution[:3])


def start_at_rest(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Put d, at rest in the configuration `set_configuration` gave it, in static
    equilibrium, its hinge angles kept: each ``intvelocity`` servo carries its cylinder's
    static force (its force is kp (act − stroke), so act = stroke + F/kp: the oil column
    compressed by its load) and each soft loop closure its static stretch (MuJoCo's soft
    equality needs a violation to carry a force: 23 µm at the boom with 2 kg in the bucket).

    From the rigid balance (`static_cylinder_forces`), Newton's method on the barrel
    pivots, the strokes and the actuator states x (9,) drives qacc(x) to zero, with a
    forward-difference Jacobian (the soft model is nearly linear in x: 2–3 iterations).
    Ends with ``mj_forward``. Returns the cylinder forces F [N], (3,).

    Raises:
        ModelError: if a cylinder would need a force beyond its actuator's force range (the
            relief pressure on its piston or annulus), or no equilibrium is found.
    """
    mujoco.mj_forward(m, d)
    actuators = [m.actuator(name) for name in names.ACTUATORS]
    qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in names.PIVOTS + names.SLIDES])
    act = np.array([a.actadr[0] for a in actuators])
    gain = np.array([a.gainprm[0] for a in actuators])
    strokes = d.qpos[qpos[3:]]
    rigid = static_cylinder_forces(m, d)
    ranges = np.array([a.forcerange for a in actuators])
    if np.any(rigid < ranges[:, 0]) or np.any(rigid > ranges[:, 1]):
        raise ModelError(f"the cylinders cannot hold this pose at rest: they would need "
                         f"{np.round(rigid, 1).tolist()} N, beyond their force range "
                         f"{np.round(ranges, 1).tolist()} N")
    d.act[act] = strokes + rigid / gain

    def residual(x: np.ndarray) -> np.ndarray:
        d.qpos[qpos], d.act[act] = x[:6], x[6:]
        mujoco.mj_forward(m, d)
        return d.qacc.copy()

    x = np.concatenate([d.qpos[qpos], d.act[act]])
    r = residual(x)
    for _ in range(_SETTLE_ITERATIONS):
        if np.abs(r).max() <= _SETTLE_TOLERANCE:
            break
        jacobian = np.empty((m.nv, x.size))
        for k in range(x.size):
            step = np.zeros(x.size)
            step[k] = _SETTLE_STEP
            jacobian[:, k] = (residual(x + step) - r) / _SETTLE_STEP
        x = x - np.linalg.lstsq(jacobian, r, rcond=None)[0]
        r = residual(x)
    forces = np.asarray(d.actuator_force[[a.id for a in actuators]])
    strokes = np.array([a.actrange for a in actuators])
    if (not np.abs(r).max() <= _SETTLE_TOLERANCE or np.any(d.act[act] < strokes[:, 0])
            or np.any(d.act[act] > strokes[:, 1])):
        raise ModelError(f"no static equilibrium at rest found (largest qacc "
                         f"{np.abs(r).max():.3g}, cylinder forces "
                         f"{np.round(forces, 1).tolist()} N)")
    return forces


def home_angles(m: mujoco.MjModel) -> np.ndarray:
    """Hinge angles of the ``home`` keyframe [rad], (3,)."""
    key = m.key(names.HOME_KEY)
    return np.array([key.qpos[m.joint(name).qposadr[0]] for name in names.HINGES])


def reset_to_home(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Reset d and set the consistent ``home`` configuration (see `set_configuration`)."""
    mujoco.mj_resetData(m, d)
    set_configuration(m, d, home_angles(m))
