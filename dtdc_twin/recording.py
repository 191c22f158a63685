"""Rerun recordings of runs: the only module that imports rerun.

A run is logged after it ends, from its `Trajectory`: every series is one entity
(``/series/<name>``) sent with `send_columns` on a ``sim_time`` timeline (no per-sample
`log` calls, deterministic content), with static series names and channel names, the
scenario text, the package versions and the summary, and a blueprint that lays out the
views; for the MuJoCo plants, the arm in 3D under ``/world`` (see `_log_scene`). The
recording id is a hash of the effective scenario: runs of different scenarios (or of one
scenario with different overrides) never share one, and the same scenario keeps its id. The
file is written under a temporary name and renamed when complete, so an interrupted write
never leaves a truncated file under the final name.

Reading back goes through Rerun's own readers: `Reader` (the catalog server on 127.0.0.1,
a dataframe per query), `series_table` (every series as one table), `blueprint_views`.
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
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from dtdc_twin import __version__, scene
from dtdc_twin.errors import OutputError, RecordingError
from dtdc_twin.machines.spec import DEFAULT_VIEWS
from dtdc_twin.output import atomic_path
from dtdc_twin.trajectory import Trajectory
from dtdc_twin.views import View, panels

APP_ID = "dtdc_twin"
TIMELINE = "sim_time"
#: Where `--spawn` finds its viewer: Rerun's default port, on the loopback interface.
VIEWER_PORT = 9876
VIEWER_URL = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
#: How long a new viewer must stay up after it listens [s]: it opens its window after its
#: port, and exits if it cannot (no display, no usable graphics).
VIEWER_SETTLE = 2.0
SERIES = "/series"
WORLD = "/world"
#: The static component naming a series' channels (``tracked``: ``vx``, ``vz``, ``omega``),
#: logged as ``rr.AnyValues(channels=…)``.
CHANNELS = "channels"
_ID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "dtdc_twin/recording")


@dataclass(frozen=True)
class RecordingContent:
    """What goes into a recording besides the trajectory.

    Attributes:
      name: recording name (the scenario's name).
      scenario_yaml: the effective scenario, as YAML (its hash is the recording id).
      summary: metric → value, stored as a table.
      units: metric → its unit, the table's unit column.
      versions: package → version, stored in the recording (default: this environment's).
      views: plot layout: the machine's views (`dtdc_twin.machines.spec.View`).
      model: the MuJoCo model of the plant, for the 3D view (with the trajectory's body
        poses); None for plants without one.
    """

    name: str
    scenario_yaml: str
    summary: Mapping[str, Any] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    versions: Mapping[str, str] = field(default_factory=lambda: package_versions())
    views: Sequence[View] = DEFAULT_VIEWS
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
    return f"{SERIES}/{series_name}"


def recording_id(scenario_yaml: str) -> str:
    """The recording id of a run: a name-based UUID (SHA-1) of its effective scenario."""
    return str(uuid.uuid5(_ID_NAMESPACE, scenario_yaml))


def plot_views(series: Iterable[str], views: Sequence[View]) -> list[View]:
    """The views of a run with these series: `views`, then one for each series that no view
    names, titled by its name and without a unit (one panel per unit of its channels), so
    that every series is in some panel (`dtdc_twin.views.panels` drops the empty ones)."""
    named = {s for view in views for s in view.series}
    return [*views, *(View(s, (s,)) for s in series if s not in named)]


def blueprint(trajectory: Trajectory, views: Sequence[View],
              with_scene: bool = False) -> rrb.Blueprint:
    """Plot views of every series (`plot_views`), one unit each (`dtdc_twin.views.panels`,
    in the data's SI unit, named with it: ``Bucket angular rate vs joystick [rad/s]``; the
    channels of a series in other units hidden in that view), the summary and the scenario
    text beside them, and the 3D scene on top when there is one."""
    plots = []
    for panel in panels(plot_views(trajectory.series, views), trajectory.series):
        overrides: dict[Any, Any] = {}
        for name, channels in panel.channels.items():
            size = len(trajectory.series[name].channels)
            if len(channels) < size:
                overrides[entity(name)] = rr.SeriesLines(
                    visible_series=[i in channels for i in range(size)])
        plots.append(rrb.TimeSeriesView(
            name=f"{panel.title} [{panel.unit}]" if panel.unit else panel.title,
            contents=[entity(s) for s in panel.channels], overrides=overrides or None))
    side = rrb.Vertical(rrb.TextDocumentView(origin="/summary", name="Summary"),
                        rrb.TextDocumentView(origin="/scenario", name="Scenario"),
                        row_shares=[1, 2])
    main: Any = rrb.Grid(*plots)
    if with_scene:
        main = rrb.Vertical(rrb.Spatial3DView(origin=WORLD, name="Arm"), main,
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
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(content.scenario_yaml))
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
        units = series.units or ("",) * len(series.channels)
        rec.log(path, rr.SeriesLines(names=[f"{label} {c} [{u}]" if u else f"{label} {c}"
                                            for c, u in zip(series.channels, units,
                                                            strict=True)]),
                static=True)
        rec.log(path, rr.AnyValues(channels=list(series.channels)), static=True)
        rec.send_columns(path, indexes=index,
                         columns=rr.Scalars.columns(scalars=series.values))
    rec.log("/scenario", rr.TextDocument(f"```yaml\n{content.scenario_yaml}```",
                                         media_type=rr.MediaType.MARKDOWN), static=True)
    versions = "\n".join(f"- {k} {v}" for k, v in content.versions.items())
    rec.log("/meta", rr.TextDocument(versions, media_type=rr.MediaType.MARKDOWN), static=True)
    rows = "\n".join(f"| {k} | {_fmt(v)} | {content.units.get(k, '')} |"
                     for k, v in content.summary.items())
    text = (f"**{content.name}**\n\n| metric | value | unit |\n|---|---|---|\n{rows}\n\n"
            f"{versions}\n")
    rec.log("/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _log_scene(rec: rr.RecordingStream, model: mujoco.MjModel, t: np.ndarray,
               poses: np.ndarray, paths: Mapping[str, np.ndarray]) -> None:
    """The body tree under ``/world`` (each body's entity under its parent body's, with its
    pose relative to the parent: static for bodies fixed to their parent, `Transform3D`
    columns per sample for the others; MuJoCo quaternions are wxyz, Rerun's xyzw); every
    geom and site once, static, under its body (``<body>/geoms/<name>``,
    ``<body>/sites/<name>``), world-body ones included; the tip path and the commanded one
    as static lines when the trajectory has them."""
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    entities = body_paths(model)
    relative = scene.relative_poses(model, poses)
    moving = scene.moving_bodies(model)
    for body in range(1, model.nbody):
        pose = relative[:, body]
        if moving[body]:
            rec.send_columns(entities[body], indexes=index, columns=rr.Transform3D.columns(
                translation=pose[:, :3], quaternion=_xyzw(pose[:, 3:])))
        else:
            rec.log(entities[body], rr.Transform3D(
                translation=pose[0, :3], quaternion=rr.Quaternion(xyzw=_xyzw(pose[0, 3:]))),
                static=True)
    if "path/tip" in paths:
        for name, color in (("path/tip", (230, 120, 20)), ("path/commanded", (40, 120, 220))):
            xz = paths[name]
            line = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
            rec.log(f"{WORLD}/{name}", rr.LineStrips3D([line], colors=[color], radii=0.002),
                    static=True)
    for geom in range(model.ngeom):
        shape = scene.geom_shape(model, geom)
        if shape is not None:
            name = model.geom(geom).name or f"geom_{geom}"
            rec.log(f"{entities[model.geom_bodyid[geom]]}/geoms/{rr.escape_entity_path_part(name)}",
                    _archetype(shape), static=True)
    for site in range(model.nsite):
        name = model.site(site).name or f"site_{site}"
        rec.log(f"{entities[model.site_bodyid[site]]}/sites/{rr.escape_entity_path_part(name)}",
                _archetype(scene.site_shape(model, site)), static=True)


def body_paths(model: mujoco.MjModel) -> list[str]:
    """Entity path of every body, (nbody,): the world body is ``/world``, every other body
    sits under its parent body's path (an unnamed body is ``body_<id>``)."""
    paths = [WORLD]
    for body in range(1, model.nbody):  # a parent's id is lower than its children's
        name = model.body(body).name or f"body_{body}"
        paths.append(f"{paths[model.body_parentid[body]]}/{rr.escape_entity_path_part(name)}")
    return paths


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.roll(wxyz, -1, axis=-1)


def _archetype(shape: scene.Shape) -> Any:
    """The Rerun archetype drawing a shape in its body's frame."""
    quat, color = _xyzw(shape.quat), np.round(shape.rgba * 255).astype(np.uint8)
    radius, half_length = shape.half_sizes[0], shape.half_sizes[2]
    if shape.kind == "box":
        return rr.Boxes3D(half_sizes=[shape.half_sizes], centers=[shape.center],
                          quaternions=[quat], colors=[color], fill_mode="solid")
    if shape.kind == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[shape.half_sizes], centers=[shape.center],
                               quaternions=[quat], colors=[color], fill_mode="solid")
    if shape.kind == "capsule":
        # Rerun's capsule runs from z = 0 to z = length; MuJoCo's is centred.
        axis = _rotation(shape.quat)[:, 2]
        return rr.Capsules3D(lengths=[2 * half_length], radii=[radius],
                             translations=[shape.center - axis * half_length],
                             quaternions=[quat], colors=[color])
    if shape.kind == "cylinder":
        return rr.Cylinders3D(lengths=[2 * half_length], radii=[radius], centers=[shape.center],
                              quaternions=[quat], colors=[color], fill_mode="solid")
    assert shape.kind == "mesh" and shape.vertices is not None
    return rr.Mesh3D(vertex_positions=shape.vertices, triangle_indices=shape.faces,
                     albedo_factor=color)


def _rotation(wxyz: np.ndarray) -> np.ndarray:
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, wxyz)
    return matrix.reshape(3, 3)


def _fmt(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


class Reader:
    """A recording opened for queries through Rerun's catalog server on 127.0.0.1 (a
    context manager; the server stops on exit).

    Raises:
      RecordingError: on entering, if the file is missing or not a readable `.rrd`.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __enter__(self) -> Reader:
        check(self.path)
        self._server = rr.server.Server(host="127.0.0.1", datasets={"run": [str(self.path)]})
        try:  # keep every link of the chain alive while reading
            self._client = self._server.client()
            self._dataset = self._client.get_dataset("run")
        except BaseException:
            self._server.shutdown()
            raise
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._server.shutdown()

    def components(self) -> dict[str, tuple[str, ...]]:
        """Entity path → its components (``Scalars:scalars``, ``Boxes3D:half_sizes``, …),
        static and temporal."""
        out: dict[str, list[str]] = {}
        for column in self._dataset.schema().component_columns():
            out.setdefault(column.entity_path, []).append(column.component)
        return {path: tuple(components) for path, components in out.items()}

    def table(self, contents: Sequence[str], index: str | None = TIMELINE) -> pa.Table:
        """The rows of these entities (entity paths or queries, e.g. ``/series/**``) on the
        `index` timeline, or their static data with `index` None; columns
        ``<entity>:<component>`` (and the timeline, as durations)."""
        reader = self._dataset.filter_contents(list(contents)).reader(index=index)
        return reader.to_arrow_table()

    def column(self, name: str, component: str) -> tuple[np.ndarray, np.ndarray]:
        """A temporal component of an entity: (t [s] (N,), values (N, instances, …)) in
        time order; NaN where the entity has no value at a time."""
        table = self.table([name])
        t = seconds(table.column(TIMELINE))
        order = np.argsort(t, kind="stable")
        return t[order], _rows(table.column(f"{name}:{component}"))[order]

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A scalar entity's samples: (t [s] (N,), values (N, k)), in time order."""
        return self.column(name, "Scalars:scalars")

    def static(self, name: str, component: str) -> list[Any]:
        """A static component's value at an entity (a list: one item per instance)."""
        return list(self.table([name], index=None).column(f"{name}:{component}")
                    .to_pylist()[0])


def check(path: str | Path) -> str:
    """The recording id of the Rerun recording (`.rrd`) at `path`; fails with one line
    unless it is a readable file holding a recording (Rerun's own `RrdReader` decodes it)."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording file")
    try:
        with warnings.catch_warnings():  # a file without a footer is read by a full scan
            warnings.simplefilter("ignore")
            stores = rr.chunk.RrdReader(path).recordings()
    except (RuntimeError, ValueError, OSError) as exc:
        reason = str(exc).rsplit(": ", 1)[-1]
        raise RecordingError(f"{path}: not a Rerun recording ({reason})") from None
    if not stores:
        raise RecordingError(f"{path}: holds no recording (only blueprints)")
    return stores[0].recording_id


def read(path: str | Path, entities: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read series back from an `.rrd` through Rerun's catalog on loopback.

    Returns:
      entity path → (t [s] (N,), values (N, k)) for each requested scalar entity.
    """
    with Reader(path) as reader:
        return {name: reader.series(name) for name in entities}


def read_text(path: str | Path, name: str) -> str:
    """The static text document at entity `name` of a recording."""
    with Reader(path) as reader:
        return str(reader.static(name, "TextDocument:text")[0])


def series_table(path: str | Path) -> pa.Table:
    """Every time series of a recording as one table, read through Rerun's catalog.

    Returns:
      columns ``sim_time`` [s] (float64), then one float64 column per channel of each series
      named ``<series>/<channel>`` (``tracked/vx``, ``controller/delta_hat/x``), series in
      entity-path order; one row per sample time, in time order; null where a series has no
      sample at that time (or its value is NaN). Channels are named by the recording's
      static ``channels`` (by their index in recordings without it).

    Raises:
      RecordingError: if the file is not a recording or holds no series.
    """
    with Reader(path) as reader:
        names = [e for e, components in reader.components().items()
                 if e.startswith(SERIES + "/") and "Scalars:scalars" in components]
        if not names:
            raise RecordingError(f"{path}: holds no time series (not a dtdc-twin recording)")
        data = reader.table([f"{SERIES}/**"])
        static = reader.table([f"{SERIES}/**"], index=None)
    t = seconds(data.column(TIMELINE))
    order = np.argsort(t, kind="stable")
    columns: dict[str, np.ndarray] = {TIMELINE: t[order]}
    for name in sorted(names):
        values = _rows(data.column(f"{name}:Scalars:scalars"))[order]
        column = f"{name}:{CHANNELS}"
        channels = (static.column(column).to_pylist()[0] if column in static.column_names
                    else None) or [str(i) for i in range(values.shape[1])]
        series = name.removeprefix(SERIES + "/")
        for channel, value in zip(channels, values.T, strict=True):
            columns[f"{series}/{channel}"] = value
    return pa.table({k: pa.array(v, type=pa.float64(), from_pandas=True)
                     for k, v in columns.items()})


def blueprint_views(path: str | Path) -> list[tuple[str, str, list[str]]]:
    """The views of the blueprint stored in a recording, as the viewer gets them: (view
    class, e.g. ``TimeSeries``; its name; its content queries, e.g. ``/series/tracked``)."""
    check(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = rr.chunk.RrdReader(path)
        views: dict[str, dict[str, Any]] = {}
        for store in reader.blueprints():
            for chunk in reader.stream(store=store):
                parts = chunk.entity_path.strip("/").split("/")
                if parts[0] != "view":
                    continue
                rows = chunk.to_record_batch().to_pydict()
                view = views.setdefault(parts[1], {})
                for component, values in rows.items():
                    if values and values[-1] is not None:
                        view[component] = values[-1]
    return [(str(v.get("ViewBlueprint:class_identifier", ["?"])[0]),
             str(v.get("ViewBlueprint:display_name", [""])[0]),
             [str(q) for q in v.get("ViewContents:query", [])]) for v in views.values()]


def seconds(column: pa.ChunkedArray) -> np.ndarray:
    """A ``sim_time`` column (durations) in seconds, float64."""
    ns = column.to_numpy().astype("timedelta64[ns]").astype(np.int64)
    return ns / 1e9


def _rows(column: pa.ChunkedArray) -> np.ndarray:
    """A column of lists (of floats, or of fixed-size vectors) as one float array (rows, …);
    NaN rows where null."""
    rows = column.to_pylist()
    shape = next((np.shape(r) for r in rows if r is not None), (0,))
    return np.array([np.full(shape, np.nan) if r is None else r for r in rows],
                    dtype=float).reshape(len(rows), *shape)
