"""Load the two-link arm MJCF with a point-mass payload at the stick tip."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from dtdc_twin.machines.two_link import names
from dtdc_twin.paths import MODELS_DIR

SCENE_XML = MODELS_DIR / "two_link_arm" / "scene.xml"
PAYLOAD_BODY = names.PAYLOAD_BODY
"""Body holding the payload: a point mass (zero inertia, at its origin) welded to the stick
at the payload site `names.PAYLOAD_SITE` (the stick tip, the stick-bucket pin)."""


def build_model(payload_mass: float = 0.0) -> mujoco.MjModel:
    """Compile `scene.xml` with the payload body's mass set in the spec.

    Args:
        payload_mass: point mass at the stick tip [kg], >= 0 (0 is no payload).

    Raises:
        ValueError: if `payload_mass` is negative or not finite.

    To pick up or drop a payload during a run, use `set_payload_mass` instead of
    recompiling.
    """
    mass = _checked_mass(payload_mass)
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    spec.body(PAYLOAD_BODY).mass = mass
    return spec.compile()


def set_payload_mass(model: mujoco.MjModel, data: mujoco.MjData, payload_mass: float) -> None:
    """Change the payload mass in place, keeping the simulation state.

    Writes `model.body_mass` of `PAYLOAD_BODY` (a welded child: no inertia to rescale, as it
    is a point mass) and calls `mj_setConst` for the mass-derived constants
    (`body_subtreemass`, `dof_invweight0`, ...). `mj_setConst` overwrites `data.qpos` with
    `qpos0`, so the integration state is saved before and restored after, then `mj_forward`
    makes `data` consistent. The result equals `build_model(payload_mass)` at the same state
    (checked in `tests/test_two_link_model.py`).

    Args:
        model: a model from `build_model`, modified in place.
        data: its data, left at the same state.
        payload_mass: new point mass at the stick tip [kg], >= 0.

    Raises:
        ValueError: if `payload_mass` is negative or not finite.
    """
    model.body_mass[model.body(PAYLOAD_BODY).id] = _checked_mass(payload_mass)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    mujoco.mj_setConst(model, data)
    mujoco.mj_setState(model, data, state, spec)
    mujoco.mj_forward(model, data)


def _checked_mass(payload_mass: float) -> float:
    mass = float(payload_mass)
    if not (math.isfinite(mass) and mass >= 0.0):
        raise ValueError(f"payload mass must be finite and >= 0 kg, got {payload_mass}")
    return mass
