"""Sweeps: one scenario over a grid of keys and Monte-Carlo samples of its uncertainty, one
result row per run, in parallel, kept in a results table that a re-run resumes from."""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import itertools
import json
import math
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from dtdc_twin.assemble import assemble, batches, spec_of
from dtdc_twin.config import NormalUncertainty, Uncertainty, UniformUncertainty, unit_of
from dtdc_twin.distributed import map_unordered
from dtdc_twin.errors import DtdcError, OutputError, ScenarioError
from dtdc_twin.inputs import load_yaml, read_text
from dtdc_twin.metrics import Summary, figure_units, summarize
from dtdc_twin.output import atomic_path, outside_transaction
from dtdc_twin.scenario import Scenario, with_overrides
from dtdc_twin.simulation import run_batch
from dtdc_twin.trajectory import Trajectory

Row = dict[str, Any]
#: Wraps the iterator of finished rows, given how many runs there are to do (a progress bar).
Progress = Callable[[Iterator[Row], int], Iterable[Row]]
RESULTS = "results.csv"
#: Largest results table a sweep resumes from [bytes].
MAX_RESULTS_BYTES = 1 << 30
#: The unit suffix of a results table's column header: ``peak_error_x [-]``.
_UNIT = re.compile(r" \[[^\]]*\]$")
_SPECS: dict[str, tuple[type[UniformUncertainty] | type[NormalUncertainty], tuple[str, str]]] = {
    "uniform": (UniformUncertainty, ("low", "high")),
    "normal": (NormalUncertainty, ("mean", "std"))}


@dataclass(frozen=True)
class Task:
    """One run of a sweep.

    Attributes:
      key: the row key: a hash of the run's effective scenario and sample index.
      point: the row's leading columns: the grid values, then ``sample`` and the drawn
        values (Monte-Carlo sweeps only).
      scenario: the validated scenario of the run.
      source: names the scenario file in error messages.
    """

    key: str
    point: Row
    scenario: Scenario
    source: str


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``key.path=v1,v2,…`` strings → key → values (each value parsed as YAML; commas
    inside brackets or braces belong to the value: ``kp=[1, 2],[3, 4]``)."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise ScenarioError(f"--grid {item}", "", "expected key.path=v1,v2,...")
        if key.strip() in grid:
            raise ScenarioError(f"--grid {item}", key.strip(), "given twice: give all its "
                                "values in one --grid")
        grid[key.strip()] = [load_yaml(v, f"--grid {item}") for v in _split_top_level(text)]
    return grid


def parse_uncertain(items: Sequence[str]) -> tuple[Uncertainty, ...]:
    """``key.path=uniform:LOW:HIGH`` or ``key.path=normal:MEAN:STD`` strings → declarations."""
    return tuple(_uncertainty(item) for item in items)


def _uncertainty(item: str) -> Uncertainty:
    key, _, spec = item.partition("=")
    kind, *numbers = spec.split(":")
    try:
        values = [float(n) for n in numbers]
    except ValueError:
        values = []
    if kind not in _SPECS or not key.strip() or len(values) != 2 \
            or not all(map(math.isfinite, values)):
        raise ScenarioError(f"--uncertain {item}", "",
                            "expected key.path=uniform:LOW:HIGH or key.path=normal:MEAN:STD")
    cls, names = _SPECS[kind]
    try:
        return cls.model_validate({"key": key.strip(), "kind": kind,
                                   **dict(zip(names, values, strict=True))})
    except ValidationError as exc:
        message = exc.errors(include_url=False)[0]["msg"].removeprefix("Value error, ")
        raise ScenarioError(f"--uncertain {item}", "", message) from None


def points(grid: Mapping[str, Sequence[Any]]) -> Iterator[Row]:
    """Every combination of the grid's values, first key slowest."""
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def plan(scenario: Scenario, grid: Mapping[str, Sequence[Any]], source: str,
         samples: int = 0, seed: int = 0, uncertain: Sequence[Uncertainty] = ()) -> list[Task]:
    """Every run of a sweep, validated and assembled once: a bad key, value or uncertainty
    raises `ScenarioError` before anything runs.

    Args:
      grid: scenario key → its values; the runs are their Cartesian product.
      samples: Monte-Carlo samples per grid point (0: none). Sample i draws the same values
        at every grid point (common random numbers), from one generator seeded by `seed`.
      uncertain: declarations added to the scenario's `uncertainty`, replacing those of the
        same key.
    """
    declared = tuple(({u.key: u for u in scenario.uncertainty}
                      | {u.key: u for u in uncertain}).values())
    _check_sampling(grid, declared, samples, bool(uncertain))
    rng = np.random.default_rng(seed)
    draws = [{u.key: u.draw(rng) for u in declared} for _ in range(samples)] or [{}]
    origins = {k: "--grid" for k in grid} | {u.key: "uncertainty" for u in declared}
    tasks = []
    for point in points(grid):
        for index, drawn in enumerate(draws):
            variant = _variant(scenario, point | drawn, origins, source)
            point = {k: _si_value(variant, k, v) for k, v in point.items()}
            columns = point | {"sample": index} | drawn if samples else point
            tasks.append(Task(_key(variant, index), columns, variant, source))
    if len({t.key for t in tasks}) < len(tasks):
        raise ScenarioError("--grid", "", "a value repeats: two runs would be the same")
    for group in batches([t.scenario for t in tasks]):  # what only building finds (q0, gains)
        try:
            assemble([tasks[i].scenario for i in group], [tasks[i].source for i in group])
        except ScenarioError as exc:
            raise _from_grid(exc, origins) from None
    return tasks


def _check_sampling(grid: Mapping[str, Sequence[Any]], declared: Sequence[Uncertainty],
                    samples: int, uncertain: bool) -> None:
    if samples < 0:
        raise ScenarioError("--samples", "", f"must be >= 0, got {samples}")
    if samples and not declared:
        raise ScenarioError("--samples", "", "nothing to draw: declare the scenario's "
                            "`uncertainty` or give --uncertain")
    if uncertain and not samples:
        raise ScenarioError("--uncertain", "", "needs --samples N")
    both = [u.key for u in declared if u.key in grid]
    if samples and both:
        raise ScenarioError("--grid", both[0], "is also drawn as an uncertainty")


def _variant(scenario: Scenario, values: Row, origins: Mapping[str, str],
             source: str) -> Scenario:
    """The scenario with `values` set; an error names the grid or the uncertainty."""
    try:
        return with_overrides(scenario, [f"{k}={_yaml(v)}" for k, v in values.items()],
                              source)
    except ScenarioError as exc:
        raise _from_grid(exc, origins) from None


def _from_grid(exc: ScenarioError, origins: Mapping[str, str]) -> ScenarioError:
    """The error, naming the grid or uncertainty entry instead of the ``--set`` it became."""
    item = exc.source.removeprefix("--set ")
    origin = origins.get(item.partition("=")[0])
    return ScenarioError(f"{origin} {item}" if origin else exc.source, exc.key, exc.message)


def _si_value(scenario: Scenario, key: str, given: Any) -> Any:
    """The value at `key` as the validated scenario holds it (in SI: ``20 ms`` → 0.02) where
    `given` was a string with a unit, else `given`."""
    if not isinstance(given, str):
        return given
    node: Any = scenario.model_dump(mode="json")
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return given
        node = node[part]
    return node if isinstance(node, int | float) else given


def units_of(scenario: Scenario, rows: Iterable[Mapping[str, Any]] = (),
             keys: Iterable[str] = ()) -> dict[str, str]:
    """The unit of each column of a sweep's rows: the scenario keys varied (`keys` and any
    of the rows' columns that is a scenario key with a unit) and every figure of merit."""
    columns = dict.fromkeys([*keys, *(k for r in rows for k in r)])
    kind = type(scenario)
    units = {k: u for k in columns if (u := unit_of(kind, k)) is not None}
    return units | figure_units(spec_of(scenario))


def _key(scenario: Scenario, sample: int) -> str:
    text = json.dumps([scenario.model_dump(mode="json"), sample], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sweep(scenario: Scenario, grid: Mapping[str, Sequence[Any]], source: str, *,
          samples: int = 0, seed: int = 0, uncertain: Sequence[Uncertainty] = (),
          jobs: int = 1, scheduler: str | None = None, out: Path | None = None,
          record: bool = False, progress: Progress | None = None) -> list[Row]:
    """Run `scenario` at every grid point (× `samples`); a run that fails or diverges is a
    row with its status, never an exception.

    The runs go in batches (`dtdc_twin.assemble.batches`: the runs that differ only in
    keys a batch may vary, such as payloads, hydraulic parameters or noise seeds, step
    together), split so that every worker has one at least.

    Args:
      grid, samples, seed, uncertain: the runs, as `plan`.
      jobs, scheduler: where the batches run, as `distributed.map_unordered`.
      out: a folder: ``results.csv`` gets each row as its batch finishes, and the runs
        already in it are not repeated; with `record`, ``runs/<key>.rrd`` per run (on the
        worker's machine).
      progress: wraps the finished rows (see `Progress`).

    Returns:
      the rows in grid order: ``key``, `Task.point`, then the `Summary` fields.
    """
    tasks = plan(scenario, grid, source, samples, seed, uncertain)
    units = units_of(scenario, [t.point for t in tasks[:1]])
    results = Results(out / RESULTS, units) if out is not None else None
    done = {t.key: results.rows[t.key] for t in tasks if results and t.key in results.rows}
    todo = [t for t in tasks if t.key not in done]
    record_dir = (out / "runs").absolute() if out is not None and record else None
    workers = jobs if scheduler is None else max(jobs, 1)
    chunks = [[todo[i] for i in piece] for group in batches([t.scenario for t in todo])
              for piece in _split(group, workers)]
    finished = (row for rows in map_unordered(
        functools.partial(evaluate_batch, record_dir=record_dir), chunks, jobs, scheduler)
        for row in rows)
    for row in progress(finished, len(todo)) if progress else finished:
        if results is not None:
            results.append(row)
        done[row["key"]] = row
    return [done[t.key] for t in tasks]


def _split(group: list[int], parts: int) -> list[list[int]]:
    """`group` cut into `parts` nearly equal pieces (fewer if it is shorter)."""
    size = max(1, math.ceil(len(group) / max(parts, 1)))
    return [group[i:i + size] for i in range(0, len(group), size)]


def evaluate_batch(tasks: Sequence[Task], record_dir: Path | None = None) -> list[Row]:
    """The tasks' rows (they share a batch): ``key``, `Task.point`, then the `Summary`
    fields, or a ``status`` of ``error: …`` for a run that raised (a batch that raises is
    run again run by run, so that one bad run does not take the others with it). With
    `record_dir`, also ``<key>.rrd`` there."""
    try:
        simulation = assemble([t.scenario for t in tasks], [t.source for t in tasks])
        trajectories = run_batch(simulation, poses=record_dir is not None)
        model = simulation.plant.model
        return [_row(t, tr, record_dir, model) for t, tr in zip(tasks, trajectories,
                                                                 strict=True)]
    except Exception as exc:  # whatever fails, the sweep goes on and the row tells
        if len(tasks) > 1:
            return [row for t in tasks for row in evaluate_batch([t], record_dir)]
        text = str(exc) if isinstance(exc, DtdcError) else f"{type(exc).__name__}: {exc}"
        return [{"key": tasks[0].key, **tasks[0].point, "status": "error: " + " ".join(
            text.split())}]


def _row(task: Task, trajectory: Trajectory, record_dir: Path | None, model: Any) -> Row:
    summary = summarize(trajectory, task.scenario.metrics, spec_of(task.scenario))
    if record_dir is not None:
        _record(task, trajectory, summary, record_dir / f"{task.key}.rrd", model)
    return {"key": task.key, **task.point, **summary.as_dict()}


def _record(task: Task, trajectory: Trajectory, summary: Summary, path: Path,
            model: Any) -> None:
    from dtdc_twin import recording
    from dtdc_twin.scenario import dump

    spec = spec_of(task.scenario)
    content = recording.RecordingContent(
        f"{task.scenario.name}_{task.key}", dump(task.scenario), summary.as_dict(),
        units=summary.units, views=spec.views, model=model)
    with outside_transaction():  # kept with the run's row, whatever the sweep does next
        recording.write(trajectory, content, path)


def failed(row: Mapping[str, Any]) -> bool:
    """Whether the row's run diverged, its controller failed it, or it raised."""
    return str(row.get("status")).startswith(("diverged", "failed", "error"))


def aggregate(rows: Iterable[Mapping[str, Any]], keys: Sequence[str], metric: str) -> list[Row]:
    """One row per combination of the `keys`' values, in first-seen order: ``runs``, ``ok``
    (those that did not fail), the mean `metric` over those and ``<metric>_max`` (NaN if
    none), and a ``status``: ``ok/runs ok``, or the first failure's if none is ok."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(json.dumps([row.get(k) for k in keys], default=str), []).append(row)
    out = []
    for members in groups.values():
        values = [float(r[metric]) for r in members if not failed(r) and metric in r]
        out.append({**{k: members[0].get(k) for k in keys}, "runs": len(members),
                    "ok": len(values),
                    "status": f"{len(values)}/{len(members)} ok" if values
                    else members[0].get("status"),
                    metric: float(np.mean(values)) if values else math.nan,
                    f"{metric}_max": max(values, default=math.nan)})
    return out


class Results:
    """A sweep's results table (CSV, one row per run, ``key`` first; a column with a unit
    has it in its header, ``peak_error_x [-]``, see `write_csv`): the finished rows by key,
    each appended to the file as it comes (the file is rewritten when a row brings new
    columns, and once on opening, which drops a row cut short by a kill)."""

    def __init__(self, path: Path, units: Mapping[str, str] | None = None) -> None:
        self.path = path
        self.units = dict(units or {})
        self.fields, self.rows = read_rows(path) if path.exists() else ([], {})
        if self.fields:
            write_csv(self.rows.values(), path, self.fields, self.units, immediate=True)

    def append(self, row: Row) -> None:
        """Add a finished run's row."""
        self.rows[row["key"]] = row
        if not set(row) <= set(self.fields):
            self.fields = list(dict.fromkeys([*self.fields, *row]))
            write_csv(self.rows.values(), self.path, self.fields, self.units,
                      immediate=True)
            return
        try:
            with self.path.open("a", newline="") as f:
                csv.DictWriter(f, self.fields).writerow(row)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot write ({exc.strerror or exc})") from None


def read_rows(path: Path) -> tuple[list[str], dict[str, Row]]:
    """The column names (without their units) and the complete rows (by key) of a results
    table; numbers come back as numbers, empty cells as absent keys."""
    try:
        text = read_text(path, max_bytes=MAX_RESULTS_BYTES)
    except ScenarioError as exc:
        raise OutputError(f"{exc} (a sweep's results table; move it away to start "
                          "afresh)") from None
    body = io.StringIO(text[: text.rfind("\n") + 1])
    try:
        header = next(csv.reader(body), [])
        fields = [_UNIT.sub("", h) for h in header]
        reader = csv.DictReader(body, fieldnames=fields)
        if fields and fields[0] != "key":
            raise OutputError(f"{path}: not a sweep's results table (its first column is not "
                              "key)")
        rows = {r["key"]: {k: v if k == "key" else _number(v) for k, v in r.items() if v}
                for r in reader if None not in r and None not in r.values()}
    except csv.Error as exc:
        raise OutputError(f"{path}: not a sweep's results table ({exc})") from None
    return fields, rows


def write_csv(rows: Iterable[Mapping[str, Any]], path: Path,
              fields: Sequence[str] | None = None,
              units: Mapping[str, str] | None = None, immediate: bool = False) -> None:
    """Write `rows` as CSV (columns: `fields`, default every key of any row); the header of
    a column with a unit in `units` is ``name [unit]``. `immediate`: in place now, not at the
    end of the command's `output.transaction` (a sweep's results table keeps its finished
    rows whatever happens later)."""
    rows = list(rows)
    fields = fields or list(dict.fromkeys(k for r in rows for k in r))
    units = units or {}
    with atomic_path(path, immediate) as tmp, tmp.open("w", newline="") as f:
        csv.writer(f).writerow([f"{k} [{units[k]}]" if units.get(k) else k for k in fields])
        csv.DictWriter(f, fieldnames=fields).writerows(rows)


def _number(text: str) -> Any:
    for parse in (int, float):
        try:
            return parse(text)
        except ValueError:
            continue
    return text


def _yaml(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def _split_top_level(text: str) -> list[str]:
    """Split at the commas that are not inside [] or {}."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(text):
        depth += (char in "[{") - (char in "]}")
        if char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]
