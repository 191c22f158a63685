"""Every model in models/, as a model collection checks its models (MuJoCo Menagerie's
model_test and model_dir_test): each folder ships its files, each scene compiles, opens in a
consistent pose (qpos0 inside the joint ranges, equality constraints satisfied, the ``home``
keyframe) and steps 0.1 s with random in-range controls without any MuJoCo warning."""

from __future__ import annotations

import ctypes.util
import os
import re
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import mujoco
import numpy as np
import pytest

from dtdc_twin.paths import MODELS_DIR

SCENES = sorted(MODELS_DIR.glob("*/scene.xml"))
IDS = [scene.parent.name for scene in SCENES]
EQUALITY = mujoco.mjtConstraint.mjCNSTR_EQUALITY
#: Largest equality-constraint residual allowed at qpos0 (m for a connect, the joint's unit
#: for a joint equality). The shipped models close their loops to about 3e-13 m there; in
#: motion the excavator's loops open by up to about 2e-5 m (its README).
EQUALITY_TOLERANCE = 1e-9
RANDOM_CONTROL_TIME = 0.1  # [s]


def test_both_models_are_found() -> None:
    assert IDS == ["excavator", "two_link_arm"]


@pytest.mark.parametrize("name", ["README.md", "LICENSE", "CHANGELOG.md", "preview.png"])
@pytest.mark.parametrize("scene", SCENES, ids=IDS)
def test_model_folder_ships_its_files(scene: Path, name: str) -> None:
    assert (scene.parent / name).is_file()


@pytest.mark.parametrize("scene", SCENES, ids=IDS)
def test_readme_shows_the_preview_and_names_the_license(scene: Path) -> None:
    readme = (scene.parent / "README.md").read_text()
    assert "![" in readme and "](preview.png)" in readme
    assert "Apache" in readme and "LICENSE" in readme
    assert not re.search(r"(^|\s)/[a-z]+/", readme), "an absolute path of a machine"
    assert "brief" not in readme.lower()


@pytest.fixture(scope="module", params=SCENES, ids=IDS)
def model(request: pytest.FixtureRequest) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(request.param))


def test_qpos0_is_inside_every_joint_range(model: mujoco.MjModel) -> None:
    limited = np.flatnonzero(model.jnt_limited)
    assert limited.size > 0
    for j in limited:
        assert int(model.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        q0 = model.qpos0[model.jnt_qposadr[j]]
        lo, hi = model.jnt_range[j]
        assert lo <= q0 <= hi, f"joint {model.joint(j).name}: qpos0 {q0} outside [{lo}, {hi}]"


def _equality_residual(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    mujoco.mj_forward(model, data)
    rows = data.efc_type == EQUALITY
    return float(np.max(np.abs(data.efc_pos[rows]), initial=0.0))


def test_equality_constraints_hold_at_qpos0(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    assert _equality_residual(model, data) <= EQUALITY_TOLERANCE
    for key in range(model.nkey):
        mujoco.mj_resetDataKeyframe(model, data, key)
        assert _equality_residual(model, data) <= EQUALITY_TOLERANCE, model.key(key).name


def test_home_keyframe_is_qpos0(model: mujoco.MjModel) -> None:
    """The viewer opens at qpos0: it is the ``home`` pose the scenarios start from."""
    np.testing.assert_allclose(model.key("home").qpos, model.qpos0, rtol=0.0, atol=1e-12)


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(data.warning.number) if n}


@pytest.mark.parametrize("start", ["reset", "home"])
def test_random_controls_step_without_warnings(model: mujoco.MjModel, start: str) -> None:
    """From a plain reset (qpos0, actuator states 0) and from the ``home`` keyframe (with
    its actuator states), random controls uniform in each ctrlrange, new every step."""
    data = mujoco.MjData(model)
    if start == "home":
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    assert np.all(model.actuator_ctrllimited)
    while data.time < RANDOM_CONTROL_TIME:
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.all(np.isfinite(data.act))


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None,
                    reason="no EGL library: MuJoCo cannot render headless here")
def test_previews_are_regenerated_by_the_script(tmp_path: Path) -> None:
    """`python -m dtdc_twin.previews` renders every model's shipped preview.png (about 2 s)."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    result = subprocess.run([sys.executable, "-m", "dtdc_twin.previews", "--out", str(tmp_path)],
                            env=env, capture_output=True, text=True, check=False, timeout=300)
    assert result.returncode == 0, result.stderr
    for scene in SCENES:
        shipped = matplotlib.image.imread(scene.parent / "preview.png")
        fresh = matplotlib.image.imread(tmp_path / scene.parent.name / "preview.png")
        assert fresh.shape == shipped.shape == (480, 640, 4)
        assert np.abs(fresh - shipped).mean() < 1 / 255  # the same picture (GL rounding aside)
