"""The recordings' 3D scene against MuJoCo: body poses relative to the parent body compose
back to MuJoCo's world poses, and every geom and site kind is a solid placed where MuJoCo
has it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dtdc_twin import scene
from dtdc_twin.machines.excavator.model import build_model as excavator_model
from dtdc_twin.machines.two_link.model import build_model as arm_model

#: Every geom kind MuJoCo draws, every site kind, nested bodies with and without joints.
EVERY_KIND = """
<mujoco>
  <asset>
    <mesh name="tetrahedron" vertex="0 0 0  0.2 0 0  0 0.3 0  0 0 0.4"/>
    <hfield name="field" nrow="3" ncol="4" size="0.6 0.4 0.2 0.05"
            elevation="0 1 2 3  1 2 3 4  2 3 4 8"/>
    <material name="red" rgba="1 0 0 1"/>
  </asset>
  <worldbody>
    <geom name="plane" type="plane" size="0 0 0.1" material="red"/>
    <geom name="finite_plane" type="plane" size="2 1 0.1" pos="0 0 -1"/>
    <geom name="height_field" type="hfield" hfield="field" pos="3 0 0" euler="0 0 30"/>
    <body name="a" pos="0 0 1" euler="20 10 5">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom name="box" type="box" size="0.1 0.2 0.3" pos="0.1 0 0" euler="10 0 40"/>
      <geom name="sphere" type="sphere" size="0.1" pos="0 0.3 0"/>
      <site name="capsule_site" type="capsule" size="0.01 0.05" pos="0 0 0.2" euler="0 30 0"/>
      <site name="box_site" type="box" size="0.01 0.02 0.03" rgba="0 1 0 1"/>
      <body name="b" pos="1 0 0" euler="0 0 60">
        <joint name="slide" type="slide" axis="1 0 0"/>
        <geom name="capsule" type="capsule" size="0.05 0.2" euler="0 90 0"/>
        <geom name="ellipsoid" type="ellipsoid" size="0.1 0.2 0.3" pos="0 0 0.4"/>
        <geom name="cylinder" type="cylinder" size="0.1 0.2" pos="0.3 0 0" euler="45 0 0"/>
        <geom name="mesh" type="mesh" mesh="tetrahedron" pos="0 0.2 0" euler="0 20 70"/>
        <site name="sphere_site" type="sphere" size="0.02"/>
        <site name="ellipsoid_site" type="ellipsoid" size="0.01 0.02 0.03"/>
        <site name="cylinder_site" type="cylinder" size="0.01 0.02"/>
        <body name="welded" pos="0 0 0.5" euler="30 0 0">
          <geom name="welded_sphere" type="sphere" size="0.05"/>
        </body>
      </body>
    </body>
    <body name="free" pos="0 2 1">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1"/>
    </body>
  </worldbody>
</mujoco>
"""


def _every_kind() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(EVERY_KIND)


MODELS = {"every_kind": _every_kind, "two_link": lambda: arm_model(300.0),
          "excavator": lambda: excavator_model(0.2)}


def _random_state(model: mujoco.MjModel, seed: int = 0) -> mujoco.MjData:
    """A data at a random configuration (quaternions normalised), forward-computed."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 + np.random.default_rng(seed).uniform(-1, 1, model.nq)
    mujoco.mj_normalizeQuat(model, data.qpos)
    mujoco.mj_forward(model, data)
    return data


def _world_pose(data: mujoco.MjData) -> np.ndarray:
    return np.concatenate([data.xpos, data.xquat], axis=1)[None]  # (1, nbody, 7)


def _same_rotation(a: np.ndarray, b: np.ndarray) -> None:
    """Two unit quaternions (w, x, y, z) of the same rotation (q and −q are one)."""
    assert abs(abs(float(np.dot(a, b))) - 1.0) < 1e-9, (a, b)


def _placed(pose: np.ndarray, shape: scene.Shape) -> np.ndarray:
    """The shape's centre and orientation in the world, (7,), from its body's world pose."""
    return scene.compose(pose, np.concatenate([shape.center, shape.quat]))


@pytest.mark.parametrize("name", list(MODELS))
def test_relative_poses_compose_back_to_the_world_poses(name: str) -> None:
    model = MODELS[name]()
    data = _random_state(model)
    world = _world_pose(data)
    relative = scene.relative_poses(model, world)
    for body in range(1, model.nbody):
        parent = model.body_parentid[body]
        back = scene.compose(world[0, parent], relative[0, body])
        np.testing.assert_allclose(back[:3], data.xpos[body], atol=1e-12)
        _same_rotation(back[3:], data.xquat[body])


@pytest.mark.parametrize("name", list(MODELS))
def test_a_body_without_joints_keeps_its_model_pose_relative_to_its_parent(name: str) -> None:
    """What the recording logs once (static) is what MuJoCo holds fixed: body_pos/quat."""
    model = MODELS[name]()
    relative = scene.relative_poses(model, _world_pose(_random_state(model, seed=3)))
    moving = scene.moving_bodies(model)
    assert not moving[0]
    for body in np.flatnonzero(~moving[1:]) + 1:
        np.testing.assert_allclose(relative[0, body, :3], model.body_pos[body], atol=1e-12)
        _same_rotation(relative[0, body, 3:], model.body_quat[body])
    for body in np.flatnonzero(moving):
        assert model.body_jntnum[body] > 0


def test_the_moving_bodies_of_the_models() -> None:
    model = _every_kind()
    assert [model.body(b).name for b in np.flatnonzero(scene.moving_bodies(model))] == [
        "a", "b", "free"]


@pytest.mark.parametrize("name", list(MODELS))
def test_every_geom_and_site_is_a_solid_where_mujoco_has_it(name: str) -> None:
    model = MODELS[name]()
    data = _random_state(model, seed=1)
    world = _world_pose(data)[0]
    for geom in range(model.ngeom):
        shape = scene.geom_shape(model, geom)
        assert shape is not None, model.geom(geom).name
        placed = _placed(world[model.geom_bodyid[geom]], shape)
        np.testing.assert_allclose(placed[:3], data.geom_xpos[geom], atol=1e-12)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[geom])
        _same_rotation(placed[3:], quat)
    for site in range(model.nsite):
        shape = scene.site_shape(model, site)
        placed = _placed(world[model.site_bodyid[site]], shape)
        np.testing.assert_allclose(placed[:3], data.site_xpos[site], atol=1e-12)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[site])
        _same_rotation(placed[3:], quat)


def test_each_kind_has_the_sizes_of_its_mujoco_element() -> None:
    model = _every_kind()
    shapes = {model.geom(g).name: scene.geom_shape(model, g) for g in range(model.ngeom)}
    sites = {model.site(s).name: scene.site_shape(model, s) for s in range(model.nsite)}
    expected = {  # name: (kind, half-sizes)
        "plane": ("box", [model.stat.extent, model.stat.extent, 0.0]),  # infinite: the extent
        "finite_plane": ("box", [2.0, 1.0, 0.0]),
        "box": ("box", [0.1, 0.2, 0.3]), "sphere": ("ellipsoid", [0.1] * 3),
        "capsule": ("capsule", [0.05, 0.05, 0.2]), "ellipsoid": ("ellipsoid", [0.1, 0.2, 0.3]),
        "cylinder": ("cylinder", [0.1, 0.1, 0.2]), "welded_sphere": ("ellipsoid", [0.05] * 3),
        "capsule_site": ("capsule", [0.01, 0.01, 0.05]), "box_site": ("box", [0.01, 0.02, 0.03]),
        "sphere_site": ("ellipsoid", [0.02] * 3),
        "ellipsoid_site": ("ellipsoid", [0.01, 0.02, 0.03]),
        "cylinder_site": ("cylinder", [0.01, 0.01, 0.02]),
    }
    solids = {**shapes, **sites}
    for name, (kind, half_sizes) in expected.items():
        shape = solids[name]
        assert shape is not None and shape.kind == kind, name
        np.testing.assert_allclose(shape.half_sizes, half_sizes, rtol=1e-6, err_msg=name)
    np.testing.assert_array_equal(solids["plane"].rgba, [1, 0, 0, 1])  # its material's
    np.testing.assert_array_equal(solids["box_site"].rgba, [0, 1, 0, 1])  # its own


def test_a_mesh_is_its_vertices_where_mujoco_puts_them() -> None:
    model = _every_kind()
    data = _random_state(model, seed=2)
    geom = model.geom("mesh").id
    shape = scene.geom_shape(model, geom)
    assert shape is not None and shape.kind == "mesh" and shape.vertices is not None
    mesh = model.geom_dataid[geom]
    local = model.mesh_vert[model.mesh_vertadr[mesh]:][:model.mesh_vertnum[mesh]]
    expected = data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T
    body = model.geom_bodyid[geom]
    rotation = data.xmat[body].reshape(3, 3)
    np.testing.assert_allclose(data.xpos[body] + shape.vertices @ rotation.T, expected,
                               atol=1e-6)  # MuJoCo stores mesh vertices in float32
    assert shape.faces is not None and shape.faces.shape == (model.mesh_facenum[mesh], 3)


def test_a_height_field_is_a_grid_of_its_elevations() -> None:
    model = _every_kind()
    shape = scene.geom_shape(model, model.geom("height_field").id)
    assert shape is not None and shape.kind == "mesh" and shape.vertices is not None
    placed = shape.vertices - shape.center  # back in the geom frame: undo the rotation
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, shape.quat)
    local = placed @ rotation.reshape(3, 3)
    rows, cols = model.hfield_nrow[0], model.hfield_ncol[0]
    sx, sy, sz, _ = model.hfield_size[0]
    assert local.shape == (rows * cols, 3)
    assert shape.faces is not None and len(shape.faces) == 2 * (rows - 1) * (cols - 1)
    np.testing.assert_allclose(local[:, 2], model.hfield_data * sz, atol=1e-12)
    np.testing.assert_allclose([local[:, 0].min(), local[:, 0].max()], [-sx, sx], atol=1e-12)
    np.testing.assert_allclose([local[:, 1].min(), local[:, 1].max()], [-sy, sy], atol=1e-12)
    assert local[:, 2].max() == pytest.approx(sz)  # the highest point at the full elevation
