"""Rerun recordings of runs: the only module that imports rerun.

A run is logged after it ends, from its `Trajectory`: every series is one entity sent with
`send_columns` on a ``sim_time`` timeline (no per-sample `log` calls, deterministic content),
with static series names, the scenario text, the package versions and the summary, and a
blueprint that lays out the views. The file is written under a temporary name and renamed
when complete, so an interrupted write never leaves a truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dtdc_twin.output import atomic_path
from dtdc_twin.trajectory import Trajectory

APP_ID = "dtdc_twin"
TIMELINE = "sim_time"

#: Plot views of the default blueprint: title → series shown in it (those that exist).
DEFAULT_VIEWS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("State vs desired", ("tracked", "desired", "measured")),
    ("Tracking error", ("error",)),
    ("Control", ("control",)),
    ("Disturbance and its estimate", ("truth", "controller/delta_hat")),
)


@dataclass(frozen=True)
class RecordingContent:
    """What goes into a recording besides the trajectory.

    Attributes:
      name: recording name (the scenario's name).
      scenario_yaml: the effective scenario, as YAML.
      versions: package → version, stored in the recording.
      summary: metric → value, stored as a table.
      views: plot layout, as `DEFAULT_VIEWS`.
    """

    name: str
    scenario_yaml: str
    versions: Mapping[str, str]
    summary: Mapping[str, Any] = field(default_factory=dict)
    views: Sequence[tuple[str, Sequence[str]]] = DEFAULT_VIEWS


def entity(series_name: str) -> str:
    """Entity path of a trajectory series."""
    return f"/series/{series_name}"


def blueprint(trajectory: Trajectory,
              views: Sequence[tuple[str, Sequence[str]]]) -> rrb.Blueprint:
    """Plot views for the series present, the summary and the scenario text beside them."""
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
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*plots), side, column_shares=[3, 1]),
                         collapse_panels=True)


def write(trajectory: Trajectory, content: RecordingContent, path: str | Path | None,
          spawn: bool = False) -> None:
    """Write `trajectory` to the `.rrd` at `path` (if given) and/or a spawned viewer."""
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid5(uuid.NAMESPACE_URL,
                                                                   content.name)))
    with contextlib.ExitStack() as stack:
        sinks: list[Any] = []
        if path is not None:
            sinks.append(rr.FileSink(str(stack.enter_context(atomic_path(path)))))
        if spawn:
            rr.spawn(connect=False, hide_welcome_screen=True)
            sinks.append(rr.GrpcSink())
        rec.set_sinks(*sinks)
        rec.send_blueprint(blueprint(trajectory, content.views))
        _log(rec, trajectory, content)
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
