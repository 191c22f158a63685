"""Rerun recordings of runs: the only module that imports rerun.

A run is logged after it ends, from its `Trajectory`: every series is one entity sent with
`send_columns` on a ``sim_time`` timeline (no per-sample `log` calls, deterministic content),
with static series names, the scenario text, the package versions and the summary, and a
blueprint that lays out the views. The file is written under a temporary name and renamed
when complete, so an interrupted write never leaves a truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dtdc_twin import __version__
from dtdc_twin.errors import OutputError
from dtdc_twin.machines.spec import DEFAULT_VIEWS
from dtdc_twin.output import atomic_path
from dtdc_twin.trajectory import Trajectory

APP_ID = "dtdc_twin"
TIMELINE = "sim_time"
#: Where `--spawn` finds its viewer: Rerun's default port, on the loopback interface.
VIEWER_PORT = 9876
VIEWER_URL = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
#: How long a new viewer must stay up after it listens [s]: it opens its window after its
#: port, and exits if it cannot (no display, no usable graphics).
VIEWER_SETTLE = 2.0

@dataclass(frozen=True)
class RecordingContent:
    """What goes into a recording besides the trajectory.

    Attributes:
      name: recording name (the scenario's name).
      scenario_yaml: the effective scenario, as YAML.
      summary: metric → value, stored as a table.
      versions: package → version, stored in the recording (default: this environment's).
      views: plot layout: the machine's views (`dtdc_twin.machines.spec.View`).
      model: the MuJoCo model of the plant, for the 3D view (with the trajectory's body
        poses); None for plants without one.
    """

    name: str
    scenario_yaml: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    versions: Mapping[str, str] = field(default_factory=lambda: package_versions())
    views: Sequence[tuple[str, Sequence[str]]] = DEFAULT_VIEWS
    model: mujoco.MjModel | None = None


def viewer_executable() -> str:
    """The Rerun viewer: ``rerun`` on PATH, else the one installed beside this Python (a
    virtual environment's ``bin``, on PATH or not); `OutputError` if there is none."""
    found = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if found is None:
        raise OutputError("--spawn: no Rerun viewer found (`rerun` is neither on PATH nor "
                          "beside this Python): pip install rerun-sdk")
    return found


def start_viewer(timeout: float = 15.0) -> None:
    """Make sure a Rerun viewer listens on `VIEWER_PORT` (loopback): the one already
    there, or a new one, started detached, waited for until it listens. A viewer that
    cannot start (no display, no usable graphics) is an `OutputError` with its first line
    of complaint, before anything runs."""
    if _listening(VIEWER_PORT):
        return
    with tempfile.TemporaryFile() as log:
        viewer = subprocess.Popen(
            [viewer_executable(), "--port", str(VIEWER_PORT), "--expect-data-soon"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
            start_new_session=True)
        deadline, listened = time.monotonic() + timeout, None
        while time.monotonic() < deadline:
            if listened is None and _listening(VIEWER_PORT):
                listened = time.monotonic()
            if listened is not None and time.monotonic() > listened + VIEWER_SETTLE:
                return  # it listens, and its window opened (or it would have exited)
            code = viewer.poll()
            if code is not None:
                log.seek(0)
                lines = log.read().decode(errors="replace").strip().splitlines()
                why = f": {' '.join(lines[-1].split())[:200]}" if lines else ""
                raise OutputError(f"--spawn: the Rerun viewer could not start (exit code "
                                  f"{code}){why}")
            time.sleep(0.1)
        viewer.terminate()
        raise OutputError(f"--spawn: the Rerun viewer did not listen on port {VIEWER_PORT} "
                          f"within {timeout:g} s")


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.settimeout(0.2)
        return probe.connect_ex(("127.0.0.1", port)) == 0


def package_versions() -> dict[str, str]:
    """Versions of this package and of the ones its results depend on."""
    out = {"dtdc_twin": __version__}
    for name in ("mujoco", "dm-control", "rerun-sdk", "numpy", "scipy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def entity(series_name: str) -> str:
    """Entity path of a trajectory series."""
    return f"/series/{series_name}"


def blueprint(trajectory: Trajectory, views: Sequence[tuple[str, Sequence[str]]],
              with_scene: bool = False) -> rrb.Blueprint:
    """Plot views for the series present, the summary and the scenario text beside them,
    and the 3D scene on top when there is one."""
    plots = [
        rrb.TimeSeriesView(name=title,
                           contents=[entity(s) for s in names if s in trajectory.series])
        for title, names in views
    ]
    plots = [p for p, (_, names) in zip(plots, views, strict=True)
             if any(s in trajectory.series for s in names)]
    side = rrb.Vertical(rrb.TextDocumentView(origin="/summary", name="Summary"),
                        rrb.TextDocumentView(origin="/scenario", name="Scenario"),
                        row_shares=[1, 2])
    main: Any = rrb.Grid(*plots)
    if with_scene:
        main = rrb.Vertical(rrb.Spatial3DView(origin="/world", name="Arm"), main,
                            row_shares=[2, 3])
    return rrb.Blueprint(rrb.Horizontal(main, side, column_shares=[3, 1]),
                         collapse_panels=True)


def write(trajectory: Trajectory, content: RecordingContent, path: str | Path | None,
          spawn: bool = False) -> None:
    """Write `trajectory` to the `.rrd` at `path` (if given) and/or a spawned viewer; a
    failed write (a full disk: Rerun's file writer stops) is an `OutputError` and leaves
    any earlier file at `path` as it was."""
    try:
        _write(trajectory, content, path, spawn)
    except RuntimeError as exc:  # what Rerun's sinks raise
        where = " and ".join([*([str(path)] if path is not None else []),
                              *(["--spawn"] if spawn else [])])
        raise OutputError(f"{where}: cannot write ({' '.join(str(exc).split())})") from None


def _write(trajectory: Trajectory, content: RecordingContent, path: str | Path | None,
           spawn: bool) -> None:
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid5(uuid.NAMESPACE_URL,
                                                                   content.name)))
    with contextlib.ExitStack() as stack:
        sinks: list[Any] = []
        if path is not None:
            sinks.append(rr.FileSink(str(stack.enter_context(atomic_path(path)))))
        if spawn:  # the viewer `start_viewer` started (or found) before the run
            sinks.append(rr.GrpcSink(VIEWER_URL))
        rec.set_sinks(*sinks)
        with_scene = content.model is not None and trajectory.body_poses is not None
        rec.send_blueprint(blueprint(trajectory, content.views, with_scene))
        _log(rec, trajectory, content)
        if with_scene:
            assert content.model is not None and trajectory.body_poses is not None
            paths = {name: s.values for name, s in trajectory.series.items()
                     if name.startswith("path/")}
            _log_scene(rec, content.model, trajectory.t, trajectory.body_poses, paths)
        rec.flush()
        rec.disconnect()


def _log(rec: rr.RecordingStream, trajectory: Trajectory, content: RecordingContent) -> None:
    index = [rr.TimeColumn(TIMELINE, duration=trajectory.t)]
    for name, series in trajectory.series.items():
        path = entity(name)
        label = name.removeprefix("controller/")
        rec.log(path, rr.SeriesLines(names=[f"{label} {c}" for c in series.channels]),
                static=True)
        rec.send_columns(path, indexes=index,
                         columns=rr.Scalars.columns(scalars=series.values))
    rec.log("/scenario", rr.TextDocument(f"```yaml\n{content.scenario_yaml}```",
                                         media_type=rr.MediaType.MARKDOWN), static=True)
    versions = "\n".join(f"- {k} {v}" for k, v in content.versions.items())
    rec.log("/meta", rr.TextDocument(versions, media_type=rr.MediaType.MARKDOWN), static=True)
    rows = "\n".join(f"| {k} | {_fmt(v)} |" for k, v in content.summary.items())
    text = f"**{content.name}**\n\n| metric | value |\n|---|---|\n{rows}\n\n{versions}\n"
    rec.log("/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _log_scene(rec: rr.RecordingStream, model: mujoco.MjModel, t: np.ndarray,
               poses: np.ndarray, paths: Mapping[str, np.ndarray]) -> None:
    """Each visible geom once (static, in its body's frame), then every moving body's pose
    per sample as `Transform3D` columns (MuJoCo quaternions are wxyz, Rerun's xyzw); the
    tip path and the commanded one as static lines when the trajectory has them."""
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for body in range(1, model.nbody):
        path = f"/world/{_body_name(model, body)}"
        if model.body_weldid[body] == 0:  # fixed to the world: one static pose
            rec.log(path, rr.Transform3D(
                translation=poses[0, body, :3],
                quaternion=rr.Quaternion(xyzw=_xyzw(poses[0, body, 3:]))), static=True)
        else:
            rec.send_columns(path, indexes=index, columns=rr.Transform3D.columns(
                translation=poses[:, body, :3], quaternion=_xyzw(poses[:, body, 3:])))
    if "path/tip" in paths:
        for name, color in (("path/tip", (230, 120, 20)), ("path/commanded", (40, 120, 220))):
            xz = paths[name]
            line = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
            rec.log(f"/world/{name}", rr.LineStrips3D([line], colors=[color], radii=0.002),
                    static=True)
    for geom in range(model.ngeom):
        body = model.geom_bodyid[geom]
        archetype = _geom_archetype(model, geom)
        if archetype is not None and body > 0:
            name = model.geom(geom).name or f"geom_{geom}"
            rec.log(f"/world/{_body_name(model, body)}/{name}", archetype, static=True)


def _body_name(model: mujoco.MjModel, body: int) -> str:
    return model.body(body).name or f"body_{body}"


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.roll(wxyz, -1, axis=-1)


def _geom_archetype(model: mujoco.MjModel, geom: int) -> Any:
    """The Rerun archetype drawing a geom in its body frame, None for unsupported types."""
    kind, size = model.geom_type[geom], model.geom_size[geom]
    pos, quat = model.geom_pos[geom], _xyzw(model.geom_quat[geom])
    color = (np.clip(model.geom_rgba[geom], 0, 1) * 255).astype(np.uint8)
    g = mujoco.mjtGeom
    if kind == g.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[quat], colors=[color],
                          fill_mode="solid")
    if kind in (g.mjGEOM_SPHERE, g.mjGEOM_ELLIPSOID):
        radii = [size[0]] * 3 if kind == g.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(half_sizes=[radii], centers=[pos], quaternions=[quat],
                               colors=[color], fill_mode="solid")
    if kind == g.mjGEOM_CAPSULE:
        # Rerun's capsule runs from z = 0 to z = length; MuJoCo's is centred.
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, model.geom_quat[geom])
        start = pos - rotation.reshape(3, 3)[:, 2] * size[1]
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[start],
                             quaternions=[quat], colors=[color])
    if kind == g.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos],
                              quaternions=[quat], colors=[color], fill_mode="solid")
    if kind == g.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, model.geom_quat[geom])
        vertices = model.mesh_vert[v0:v0 + nv] @ rotation.reshape(3, 3).T + pos
        return rr.Mesh3D(vertex_positions=vertices, triangle_indices=model.mesh_face[f0:f0 + nf],
                         albedo_factor=color)
    return None


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def read(path: str | Path, entities: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read series back from an `.rrd` through Rerun's catalog on loopback.

    Returns:
      entity path → (t [s] (N,), values (N, k)) for each requested scalar entity.
    """
    server = rr.server.Server(host="127.0.0.1", datasets={"run": [str(path)]})
    try:
        client = server.client()  # keep every link of the chain alive while reading
        dataset = client.get_dataset("run")
        out = {}
        for name in entities:
            table = dataset.filter_contents([name]).reader(index=TIMELINE).to_arrow_table()
            column = f"{name}:Scalars:scalars"
            t = table.column(TIMELINE).to_numpy().astype("timedelta64[ns]").astype(np.int64)
            values = np.array(table.column(column).to_pylist(), dtype=float)
            order = np.argsort(t, kind="stable")
            out[name] = (t[order] * 1e-9, values[order])
        return out
    finally:
        server.shutdown()


def read_text(path: str | Path, name: str) -> str:
    """The static text document at entity `name` of a recording."""
    server = rr.server.Server(host="127.0.0.1", datasets={"run": [str(path)]})
    try:
        client = server.client()  # keep every link of the chain alive while reading
        dataset = client.get_dataset("run")
        table = dataset.filter_contents([name]).reader(index=None).to_arrow_table()
        return str(table.column(f"{name}:TextDocument:text").to_pylist()[0][0])
    finally:
        server.shutdown()
