"""A MuJoCo model as the recordings' 3D scene: its body tree and the shapes of its geoms and
sites, each in its body's frame (plain numpy; `dtdc_twin.recording` draws them).

Each body's pose is given relative to its parent body, so that a viewer composing the
transforms down the body tree puts every body where MuJoCo has it. Quaternions are
MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

#: MuJoCo's rgba of a geom that has not set one: its material's colour shows instead.
_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class Shape:
    """A solid in its body's frame.

    Attributes:
      kind: ``box``, ``ellipsoid``, ``capsule``, ``cylinder`` or ``mesh``.
      center: its centre [m], (3,).
      quat: its orientation (w, x, y, z), (4,).
      half_sizes: box and ellipsoid half-sizes [m]; capsule and cylinder (radius,
        radius, half-length), along its z axis; zeros for a mesh. (3,)
      rgba: colour in [0, 1], (4,).
      vertices: a mesh's vertices in the body frame [m], (nv, 3); None otherwise.
      faces: a mesh's triangles (indices into vertices), (nf, 3); None otherwise.
    """

    kind: str
    center: NDArray[np.float64]
    quat: NDArray[np.float64]
    half_sizes: NDArray[np.float64]
    rgba: NDArray[np.float64]
    vertices: NDArray[np.float64] | None = None
    faces: NDArray[np.int32] | None = None


def moving_bodies(model: mujoco.MjModel) -> NDArray[np.bool_]:
    """Whether each body can move relative to its parent (it has joints or is a mocap
    body), (nbody,); the others keep the pose of the model's ``body_pos``/``body_quat``."""
    moving = (model.body_jntnum > 0) | (model.body_mocapid >= 0)
    moving[0] = False
    return np.asarray(moving)


def relative_poses(model: mujoco.MjModel, poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each body's pose in its parent's frame from world poses.

    Args:
      poses: (N, nbody, 7): position [m] then quaternion (w, x, y, z), in the world frame.

    Returns:
      (N, nbody, 7): p = R_parentᵀ (x − x_parent), q = q̄_parent ⊗ q; the world body's
      is the identity.
    """
    parent = poses[:, model.body_parentid]
    inverse = _conjugate(parent[..., 3:])
    position = _rotate(inverse, poses[..., :3] - parent[..., :3])
    quat = _multiply(inverse, poses[..., 3:])
    out = np.concatenate([position, quat], axis=-1)
    out[:, 0] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    return out


def compose(parent: NDArray[np.float64], child: NDArray[np.float64]) -> NDArray[np.float64]:
    """The world pose of a child from its parent's world pose and its pose relative to the
    parent, (..., 7) each (the inverse of `relative_poses`)."""
    position = parent[..., :3] + _rotate(parent[..., 3:], child[..., :3])
    return np.concatenate([position, _multiply(parent[..., 3:], child[..., 3:])], axis=-1)


def geom_shape(model: mujoco.MjModel, geom: int) -> Shape | None:
    """The solid drawing a geom in its body's frame, or None for an SDF without a mesh.

    Spheres are ellipsoids of equal radii; a plane is a flat box of its half-sizes (an
    infinite plane, size 0, spans the model's extent); a height field and a mesh are
    triangle meshes.
    """
    g = mujoco.mjtGeom
    kind, size = int(model.geom_type[geom]), model.geom_size[geom].astype(float)
    pos, quat = model.geom_pos[geom].astype(float), model.geom_quat[geom].astype(float)
    rgba = _colour(model, model.geom_rgba[geom], model.geom_matid[geom])
    if kind == g.mjGEOM_PLANE:
        extent = float(model.stat.extent)
        half = [size[0] or extent, size[1] or extent, 0.0]
        return Shape("box", pos, quat, np.array(half), rgba)
    if kind == g.mjGEOM_HFIELD:
        vertices, faces = _height_field(model, int(model.geom_dataid[geom]))
        return _mesh(vertices, faces, pos, quat, rgba)
    if kind in (g.mjGEOM_MESH, g.mjGEOM_SDF):
        mesh = int(model.geom_dataid[geom])
        if mesh < 0:
            return None
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        return _mesh(model.mesh_vert[v0:v0 + nv].astype(float),
                     model.mesh_face[f0:f0 + nf].astype(np.int32), pos, quat, rgba)
    return _primitive(kind, size, pos, quat, rgba)


def site_shape(model: mujoco.MjModel, site: int) -> Shape:
    """The solid drawing a site (a sphere, capsule, ellipsoid, cylinder or box) in its
    body's frame."""
    shape = _primitive(int(model.site_type[site]), model.site_size[site].astype(float),
                       model.site_pos[site].astype(float), model.site_quat[site].astype(float),
                       _colour(model, model.site_rgba[site], model.site_matid[site]))
    assert shape is not None
    return shape


def _primitive(kind: int, size: NDArray[np.float64], pos: NDArray[np.float64],
               quat: NDArray[np.float64], rgba: NDArray[np.float64]) -> Shape | None:
    g = mujoco.mjtGeom
    if kind == g.mjGEOM_BOX:
        return Shape("box", pos, quat, size.copy(), rgba)
    if kind == g.mjGEOM_SPHERE:
        return Shape("ellipsoid", pos, quat, np.full(3, size[0]), rgba)
    if kind == g.mjGEOM_ELLIPSOID:
        return Shape("ellipsoid", pos, quat, size.copy(), rgba)
    if kind == g.mjGEOM_CAPSULE:
        return Shape("capsule", pos, quat, np.array([size[0], size[0], size[1]]), rgba)
    if kind == g.mjGEOM_CYLINDER:
        return Shape("cylinder", pos, quat, np.array([size[0], size[0], size[1]]), rgba)
    return None


def _mesh(vertices: NDArray[np.float64], faces: NDArray[np.int32], pos: NDArray[np.float64],
          quat: NDArray[np.float64], rgba: NDArray[np.float64]) -> Shape:
    """A mesh given in its geom's frame, moved into the body frame."""
    body_frame = pos + _rotate(np.broadcast_to(quat, (len(vertices), 4)), vertices)
    return Shape("mesh", pos, quat, np.zeros(3), rgba, body_frame, faces)


def _height_field(model: mujoco.MjModel, field: int
                  ) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """A height field's surface as triangles in its geom's frame: rows along y and columns
    along x spanning ±size[0], ±size[1], elevation data × size[2] (MuJoCo's layout)."""
    rows, cols = int(model.hfield_nrow[field]), int(model.hfield_ncol[field])
    sx, sy, sz, _ = model.hfield_size[field]
    start = model.hfield_adr[field]
    z = model.hfield_data[start:start + rows * cols].reshape(rows, cols) * sz
    y, x = np.meshgrid(np.linspace(-sy, sy, rows), np.linspace(-sx, sx, cols), indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).ravel()
    b, c, d = a + 1, a + cols, a + cols + 1
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return vertices, faces.astype(np.int32)


def _colour(model: mujoco.MjModel, rgba: NDArray[np.float32], material: int
            ) -> NDArray[np.float64]:
    """The colour MuJoCo shows: the element's rgba, or its material's when it set none."""
    if material >= 0 and np.array_equal(rgba, _DEFAULT_RGBA):
        rgba = model.mat_rgba[material]
    return np.clip(np.asarray(rgba, dtype=float), 0.0, 1.0)


def _conjugate(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton products a ⊗ b of (w, x, y, z) quaternions, (..., 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def _rotate(q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """v rotated by the unit quaternions q: (..., 4), (..., 3) → (..., 3)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
