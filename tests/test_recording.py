"""A run's `.rrd` holds what was logged and shows it all, as read back through Rerun's own
readers (its catalog server on loopback, its RRD reader for the stored blueprint)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np
import pyarrow.csv
import pyarrow.parquet
import pytest

from dtdc_twin import recording, scenario, scene
from dtdc_twin.assemble import assemble, spec_of
from dtdc_twin.cli import main
from dtdc_twin.errors import OutputError
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.simulation import run
from dtdc_twin.trajectory import Trajectory
from dtdc_twin.views import View
from tests.helpers import FIRST_ORDER, run_file

#: A short run of every machine.
RUNS = {
    "first_order": (FIRST_ORDER / "fig2_dt_tdc_T04.yaml", []),
    "two_link": (SCENARIOS_DIR / "two_link" / "pickup_300kg_dt_tdc.yaml",
                 ["duration=1", "metrics.transient=0.5", "metrics.final_window=0.5",
                  "plant.payload_changes=[{time: 0.5, mass: 300}]"]),
    "excavator": (SCENARIOS_DIR / "excavator" / "digging_dt_tdc.yaml",
                  ["duration=2", "plant.payload_mass=0.2"]),
}
SHAPES = ("Boxes3D", "Ellipsoids3D", "Capsules3D", "Cylinders3D", "Mesh3D")


class Recorded(NamedTuple):
    scenario: scenario.Scenario
    trajectory: Trajectory
    model: mujoco.MjModel | None
    path: Path


@pytest.fixture(scope="module", params=list(RUNS))
def recorded(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
             ) -> Recorded:
    path, overrides = RUNS[request.param]
    sc = scenario.load(path, overrides)
    simulation = assemble(sc, str(path))
    trajectory = run(simulation, poses=True)
    out = tmp_path_factory.mktemp("rrd") / f"{request.param}.rrd"
    content = recording.RecordingContent(sc.name, scenario.dump(sc), {"status": "x"},
                                         views=spec_of(sc).views, model=simulation.plant.model)
    recording.write(trajectory, content, out)
    return Recorded(sc, trajectory, simulation.plant.model, out)


@pytest.fixture(scope="module")
def components(recorded: Recorded) -> dict[str, tuple[str, ...]]:
    with recording.Reader(recorded.path) as reader:
        return reader.components()


def test_every_series_comes_back_with_its_values_and_channels(recorded: Recorded) -> None:
    tr, names = recorded.trajectory, list(recorded.trajectory.series)
    back = recording.read(recorded.path, [recording.entity(n) for n in names])
    with recording.Reader(recorded.path) as reader:
        channels = {n: reader.static(recording.entity(n), recording.CHANNELS) for n in names}
    for name in names:
        t, values = back[recording.entity(name)]
        np.testing.assert_allclose(t, tr.t, atol=1e-9)
        np.testing.assert_array_equal(values, tr[name])
        assert tuple(channels[name]) == tr.series[name].channels


def test_every_series_is_in_a_view_of_the_stored_blueprint(
        recorded: Recorded, components: dict[str, tuple[str, ...]]) -> None:
    """Every scalar entity of the file is named by a time-series view of the blueprint the
    viewer loads with it; the machine's own views are there under their titles."""
    views = recording.blueprint_views(recorded.path)
    shown = {q for kind, _, queries in views if kind == "TimeSeries" for q in queries}
    logged = {e for e, c in components.items() if "Scalars:scalars" in c}
    assert logged == {recording.entity(s) for s in recorded.trajectory.series}
    assert logged <= shown, sorted(logged - shown)
    titles = {name for _, name, _ in views}
    for view in spec_of(recorded.scenario).views:  # each with the unit of what it shows
        if any(n in recorded.trajectory.series for n in view.series):
            assert f"{view.title} [{view.unit}]" in titles
    assert ("3D" in {kind for kind, _, _ in views}) == (recorded.model is not None)


def test_the_panels_are_the_views_then_one_per_series_no_view_names() -> None:
    views = [View("A", ("a", "b", "missing"), "m"), View("Nothing here", ("missing",)),
             View("C", ("c",), "m/s")]
    assert recording.plot_views(["c", "x", "a", "b", "y"], views) == [
        *views, View("x", ("x",)), View("y", ("y",))]


def _expected_body_paths(model: mujoco.MjModel) -> list[str]:
    """/world/<name of the root>/…/<name of the body>, following MuJoCo's parents."""
    out = []
    for body in range(model.nbody):
        chain = []
        while body:
            chain.append(model.body(body).name)
            body = model.body_parentid[body]
        out.append("/".join(["/world", *reversed(chain)]))
    return out


def test_every_geom_and_site_is_drawn_under_its_body(
        recorded: Recorded, components: dict[str, tuple[str, ...]]) -> None:
    model = recorded.model
    if model is None:
        assert not any(e.startswith("/world") for e in components)
        return
    bodies = _expected_body_paths(model)
    assert recording.body_paths(model) == bodies
    for body in bodies[1:]:
        assert "Transform3D:translation" in components[body], body
    drawn = {f"{bodies[model.geom_bodyid[g]]}/geoms/{model.geom(g).name}"
             for g in range(model.ngeom)}
    drawn |= {f"{bodies[model.site_bodyid[s]]}/sites/{model.site(s).name}"
              for s in range(model.nsite)}
    for path in drawn:
        assert any(c.startswith(SHAPES) for c in components[path]), path
    assert "/world/geoms/floor" in drawn  # world-body geoms too
    if recorded.scenario.plant.kind == "excavator":
        assert {"/world/geoms/stand", "/world/base/boom/stick/bucket/sites/tip",
                "/world/base/boom/stick/bucket/payload/sites/payload"} <= drawn
    else:
        payload = "/world/base/boom/stick/payload/geoms/payload"
        with recording.Reader(recorded.path) as reader:
            half_sizes = reader.static(payload, "Ellipsoids3D:half_sizes")
        np.testing.assert_allclose(half_sizes, [[model.geom("payload").size[0]] * 3])


def test_a_capsule_is_centred_where_mujoco_centres_it(recorded: Recorded) -> None:
    """Rerun's capsule starts at its translation and runs `length` along its z axis; MuJoCo's
    is centred on the geom's position."""
    model = recorded.model
    capsules = [] if model is None else [
        g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    if model is None or not capsules:
        return
    bodies = recording.body_paths(model)
    with recording.Reader(recorded.path) as reader:
        for geom in capsules:
            path = f"{bodies[model.geom_bodyid[geom]]}/geoms/{model.geom(geom).name}"
            start = np.array(reader.static(path, "Capsules3D:translations")[0])
            xyzw = np.array(reader.static(path, "Capsules3D:quaternions")[0], dtype=float)
            length = reader.static(path, "Capsules3D:lengths")[0]
            rotation = np.empty(9)
            mujoco.mju_quat2Mat(rotation, np.roll(xyzw, 1))
            centre = start + rotation.reshape(3, 3)[:, 2] * length / 2
            np.testing.assert_allclose(centre, model.geom_pos[geom], atol=1e-6)
            assert length == pytest.approx(2 * model.geom_size[geom, 1], rel=1e-6)


def _transform(reader: recording.Reader, entity: str, n: int) -> np.ndarray:
    """An entity's Transform3D at each of the n samples, (n, 7), quaternion (w, x, y, z):
    its static one if it has one, else its per-sample columns."""
    static = reader.table([entity], index=None)
    parts = []
    for component in ("Transform3D:translation", "Transform3D:quaternion"):
        if f"{entity}:{component}" in static.column_names:
            value = np.array(reader.static(entity, component), dtype=float).reshape(1, -1)
            parts.append(np.repeat(value, n, axis=0))
        else:
            t, values = reader.column(entity, component)
            assert len(t) == n
            parts.append(values[:, 0])
    return np.concatenate([parts[0], np.roll(parts[1], 1, axis=1)], axis=1)


def test_the_transforms_put_every_body_where_mujoco_had_it(recorded: Recorded) -> None:
    """Composing the logged transforms down each entity path (as the viewer does) gives
    MuJoCo's world pose of every body at every sample (to the float32 Rerun stores)."""
    model, poses = recorded.model, recorded.trajectory.body_poses
    if model is None or poses is None:
        return
    n = len(poses)
    paths = recording.body_paths(model)
    with recording.Reader(recorded.path) as reader:
        world = np.zeros((n, model.nbody, 7))
        world[:, 0, 3] = 1.0
        for body in range(1, model.nbody):
            relative = _transform(reader, paths[body], n)
            world[:, body] = scene.compose(world[:, model.body_parentid[body]], relative)
    np.testing.assert_allclose(world[..., :3], poses[..., :3], atol=2e-6)
    dots = np.abs(np.sum(world[..., 3:] * poses[..., 3:], axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)
    moved = np.ptp(poses[:, 1:, :3], axis=0).max()
    assert moved > 1e-3  # the arm did move: the check is not one of a still pose


def test_export_writes_every_channel_as_a_column(
        recorded: Recorded, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tr = recorded.trajectory
    tables = {}
    for suffix, read in ((".parquet", pyarrow.parquet.read_table),
                         (".csv", pyarrow.csv.read_csv)):
        out = tmp_path / f"run{suffix}"
        assert main(["export", str(recorded.path), "--out", str(out)]) == 0
        assert f"{len(tr.t)} samples" in capsys.readouterr().out
        tables[suffix] = read(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.parquet"]
    columns = ["sim_time", *(f"{name}/{c}" for name in sorted(tr.series)
                             for c in tr.series[name].channels)]
    for table in tables.values():
        assert sorted(table.column_names) == sorted(columns)
        np.testing.assert_allclose(table.column("sim_time").to_numpy(), tr.t, atol=1e-9)
        for name, series in tr.series.items():
            for i, channel in enumerate(series.channels):
                values = table.column(f"{name}/{channel}").to_numpy()
                np.testing.assert_array_equal(values, series.values[:, i])
    if recorded.scenario.plant.kind == "excavator":
        assert "tracked/vx" in tables[".parquet"].column_names


def test_the_recording_id_follows_the_effective_scenario(tmp_path: Path) -> None:
    """One id per effective scenario: an override changes it, the same scenario keeps it."""
    def recorded_id(name: str, *overrides: str) -> str:
        out = tmp_path / f"{name}.rrd"
        sets = [a for o in overrides for a in ("--set", o)]
        assert main(["run", str(FIRST_ORDER / "fig2_dt_tdc_T04.yaml"), "--out", str(out),
                     *sets]) == 0
        return recording.check(out)

    base = recorded_id("base")
    assert recorded_id("again") == base
    assert recorded_id("noisy", "sensors.noise_std=0.01") != base
    assert recorded_id("seeded", "sensors.noise_std=0.01", "seed=3") not in (
        base, recorded_id("noisy_again", "sensors.noise_std=0.01"))
    sc = scenario.load(FIRST_ORDER / "fig2_dt_tdc_T04.yaml")
    assert base == recording.recording_id(scenario.dump(sc))


@pytest.mark.parametrize(("make", "message"), [
    (lambda p: None, "no such recording file"),
    (lambda p: p.write_text("name: not a recording\n"), "not a Rerun recording"),
    (lambda p: p.write_bytes(b"RRF2" + bytes(200)), "not a Rerun recording"),
])
def test_export_of_a_bad_input_is_one_line_exit_2_and_writes_nothing(
        tmp_path: Path, make: Any, message: str) -> None:
    source = tmp_path / "in.rrd"
    make(source)
    out = tmp_path / "table.csv"
    out.write_text("earlier")
    result = subprocess.run([sys.executable, "-m", "dtdc_twin.cli", "export", str(source),
                             "--out", str(out)], capture_output=True, text=True, check=False)
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
    assert str(source) in result.stderr and "Traceback" not in result.stderr
    assert out.read_text() == "earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["table.csv", *(["in.rrd"] if source.exists() else [])])


def test_export_refuses_an_unknown_table_format_before_reading(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path / "missing.rrd"), "--out",
                 str(tmp_path / "t.xlsx")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"dtdc-twin: error: --out {tmp_path / 't.xlsx'}: must end in .parquet or .csv")


def test_a_recording_without_series_is_refused(tmp_path: Path) -> None:
    _, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T04.yaml")
    empty = tmp_path / "empty.rrd"
    bare = Trajectory(t=tr.t, series={}, status="completed", diverged_at=None, wall_time=0.0)
    recording.write(bare, recording.RecordingContent("empty", "name: empty\n"), empty)
    with pytest.raises(recording.RecordingError, match="holds no time series"):
        recording.series_table(empty)


def test_scenario_text_and_versions_are_stored(tmp_path: Path) -> None:
    sc, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T04.yaml")
    path = tmp_path / "run.rrd"
    content = recording.RecordingContent(sc.name, scenario.dump(sc), {"status": tr.status},
                                         versions={"dtdc_twin": "test"})
    recording.write(tr, content, path)
    assert scenario.dump(sc) in recording.read_text(path, "/scenario")
    assert "dtdc_twin test" in recording.read_text(path, "/meta")
    assert "converged" in recording.read_text(path, "/summary")
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    sc, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T04.yaml")
    target = tmp_path / "keep.rrd"
    target.write_bytes(b"earlier output")

    class FailingMidWrite(dict[str, str]):
        def items(self) -> Any:
            raise OSError(28, "No space left on device")

    broken = recording.RecordingContent(sc.name, "", versions=FailingMidWrite())
    with pytest.raises(OutputError, match=r"keep\.rrd: cannot write"):
        recording.write(tr, broken, target)
    assert target.read_bytes() == b"earlier output"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.rrd"]
