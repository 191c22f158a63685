"""Logs of a machine: what a calibration is fitted to, read from CSV, Parquet or a `.rrd`.

A log is a table, one row per sample at a uniform period T, with a header naming each column
and its unit in brackets:

    time [s], <inputs>, <measurements>[, p_supply [Pa]][, payload [kg]]

- excavator: ``u_boom [1]``, ``u_stick [1]``, ``u_bucket [1]``, the PWM commands in
  [−1, 1] sent at t_k and held until t_k+1; ``s_boom [m]``, ``s_stick [m]``,
  ``s_bucket [m]``, the cylinder strokes measured at t_k; optionally ``p_supply [Pa]``, the
  pump's outlet pressure, absolute;
- two-link arm: ``tau1 [N·m]``, ``tau2 [N·m]`` (``N*m`` and ``Nm`` are accepted too), the
  joint torques; ``q1 [rad]``, ``q2 [rad]``, the joint angles;
- both: optionally ``payload [kg]``, constant over the log (None: unknown, the scenario's or
  the fitted value). Other columns are ignored.

A `.rrd` written by ``dtdc-twin run`` (or ``excite --log``) is read directly: its
``measured`` and ``control`` series, the supply pressure of its truth, and the payload of
the scenario stored in it.

Every problem is a `LogError`: one line naming the file and the column.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from dtdc_twin.errors import DtdcError
from dtdc_twin.output import atomic_path

Vector = NDArray[np.float64]

#: Accepted spellings of each unit.
UNITS: Mapping[str, tuple[str, ...]] = {
    "1": ("1", "-"), "s": ("s",), "m": ("m",), "rad": ("rad",), "Pa": ("Pa",),
    "kg": ("kg",), "N·m": ("N·m", "N*m", "Nm", "N m"),
}
#: Largest relative deviation of a sample interval from the log's period.
PERIOD_TOLERANCE = 0.01
FORMATS = (".csv", ".parquet", ".rrd")
_HEADER = re.compile(r"^\s*([^\[\]]*?)\s*(?:\[([^\[\]]*)\])?\s*$")


class LogError(DtdcError, ValueError):
    """A log is malformed: `source` the file, `column` the column at fault (or "")."""

    def __init__(self, source: str, column: str, message: str) -> None:
        self.source, self.column, self.message = source, column, message
        where = f"{source}: column {column}" if column else source
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class Column:
    """A column of a machine's logs: name, unit and the range its values must lie in,
    `what` naming the range in errors."""

    name: str
    unit: str
    low: float = -math.inf
    high: float = math.inf
    what: str = "range"

    @property
    def header(self) -> str:
        return f"{self.name} [{self.unit}]"


@dataclass(frozen=True)
class LogSchema:
    """The columns of one machine's logs.

    Attributes:
      machine: the plant kind the logs are of.
      inputs: the commands, in the plant's input order.
      outputs: the measurements, in the plant's sensor order.
      pressure: the optional pressure column, None if the machine has none.
      payload: the optional payload column.
      pressure_truth: where a recording keeps that pressure: (truth group, channel index,
        factor to Pa).
    """

    machine: str
    inputs: tuple[Column, ...]
    outputs: tuple[Column, ...]
    pressure: Column | None
    payload: Column
    pressure_truth: tuple[str, int, float] | None = None

    @property
    def columns(self) -> tuple[Column, ...]:
        extra = (self.pressure,) if self.pressure is not None else ()
        return (TIME, *self.inputs, *self.outputs, *extra, self.payload)


TIME = Column("time", "s")


@dataclass(frozen=True)
class MachineLog:
    """One validated log.

    Attributes:
      source: the file.
      t: sample times [s], (N,), uniform at `period`.
      u: commands held over [t_k, t_k+1), (N, p), in the schema's input units.
      y: measurements at t_k, (N, ny), in the schema's output units.
      pressure: the pressure at t_k [Pa], (N,), or None.
      payload: the payload [kg] or None (not logged).
    """

    source: str
    t: Vector
    u: Vector
    y: Vector
    pressure: Vector | None
    payload: float | None

    @property
    def period(self) -> float:
        """T [s], the median sample interval."""
        return float(np.median(np.diff(self.t)))

    @property
    def n_samples(self) -> int:
        return int(self.t.size)


def read(path: str | Path, schema: LogSchema) -> MachineLog:
    """Read and validate a log (.csv, .parquet or .rrd)."""
    source = str(path)
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise LogError(source, "", f"unknown log format {suffix or '(no suffix)'!r} "
                       f"(allowed: {', '.join(FORMATS)})")
    if not Path(path).is_file():
        raise LogError(source, "", "no such file")
    if suffix == ".csv":
        columns = _read_csv(source)
    elif suffix == ".parquet":
        columns = _read_parquet(source)
    else:
        columns = _read_rrd(source, schema)
    return validate(source, schema, columns)


def read_all(paths: Sequence[str | Path], schema: LogSchema) -> list[MachineLog]:
    """Read every log; all of them must share one period."""
    logs = [read(p, schema) for p in paths]
    for log in logs[1:]:
        if abs(log.period - logs[0].period) > 1e-9 * logs[0].period:
            raise LogError(log.source, "time", f"period {log.period:g} s, but "
                           f"{logs[0].source} has {logs[0].period:g} s (allowed: one period "
                           "for all the logs of a calibration)")
    return logs


def validate(source: str, schema: LogSchema,
             columns: Mapping[str, tuple[str | None, Vector]]) -> MachineLog:
    """A `MachineLog` from named columns (name → (unit or None, values)), every check done:
    required columns present, units, finite values, time strictly increasing and uniform,
    at least one period long, values inside their ranges, a constant payload."""
    present = ", ".join(columns) or "no columns"
    required = (TIME, *schema.inputs, *schema.outputs)
    for column in required:
        if column.name not in columns:
            raise LogError(source, column.name, f"missing (write {column.header!r}; the log "
                           f"has: {present})")
    optional = [c for c in (schema.pressure, schema.payload) if c is not None]
    values: dict[str, Vector] = {}
    for column in (*required, *optional):
        if column.name not in columns:
            continue
        unit, data = columns[column.name]
        if unit is None:
            raise LogError(source, column.name, f"no unit in the header (write "
                           f"{column.header!r})")
        if unit not in UNITS[column.unit]:
            raise LogError(source, column.name, f"unit {unit!r} (allowed: "
                           f"{', '.join(UNITS[column.unit])})")
        values[column.name] = data
    t = values["time"]
    for name, data in values.items():
        bad = np.flatnonzero(~np.isfinite(data))
        if bad.size:
            k = int(bad[0])
            when = f" (t = {t[k]:g} s)" if name != "time" and np.isfinite(t[k]) else ""
            raise LogError(source, name, f"not a finite number at sample {k}{when}: "
                           f"{data[k]}")
    _check_time(source, t)
    for column in (*schema.inputs, *schema.outputs, *optional):
        if column.name in values:
            _check_range(source, column, values[column.name], t)
    payload = None
    if schema.payload.name in values:
        masses = values[schema.payload.name]
        if np.ptp(masses) > 0:
            k = int(np.flatnonzero(masses != masses[0])[0])
            raise LogError(source, schema.payload.name, f"changes from {masses[0]:g} to "
                           f"{masses[k]:g} kg at t = {t[k]:g} s (allowed: one payload per "
                           "log)")
        payload = float(masses[0])
    pressure = None
    if schema.pressure is not None and schema.pressure.name in values:
        pressure = values[schema.pressure.name].copy()
    stack = [np.stack([values[c.name] for c in group], axis=1)
             for group in (schema.inputs, schema.outputs)]
    return MachineLog(source, t.copy(), stack[0], stack[1], pressure, payload)


def _check_time(source: str, t: Vector) -> None:
    if t.size < 2:
        raise LogError(source, "time", f"{t.size} sample(s): a log must span at least one "
                       "period")
    step = np.diff(t)
    if np.any(step <= 0.0):
        k = int(np.flatnonzero(step <= 0.0)[0]) + 1
        kind = "duplicate time" if step[k - 1] == 0.0 else "not increasing"
        raise LogError(source, "time", f"{kind} at sample {k}: t = {t[k]:g} s after "
                       f"{t[k - 1]:g} s")
    period = float(np.median(step))
    off = np.abs(step - period) > PERIOD_TOLERANCE * period
    if np.any(off):
        k = int(np.flatnonzero(off)[0]) + 1
        raise LogError(source, "time", f"sampling not uniform: {step[k - 1]:g} s between "
                       f"samples {k - 1} and {k}, the log's period is {period:g} s (allowed: "
                       f"within {PERIOD_TOLERANCE:.0%})")


def _check_range(source: str, column: Column, data: Vector, t: Vector) -> None:
    outside = (data < column.low) | (data > column.high)
    if np.any(outside):
        k = int(np.flatnonzero(outside)[0])
        unit = "" if column.unit == "1" else f" {column.unit}"
        raise LogError(source, column.name, f"{data[k]:g}{unit} at sample {k} "
                       f"(t = {t[k]:g} s) is outside {column.what} [{column.low:g}, "
                       f"{column.high:g}]{unit}")


def _split_header(text: str) -> tuple[str, str | None]:
    match = _HEADER.match(text)
    if match is None:
        return text.strip(), None
    name, unit = match.group(1), match.group(2)
    return name, None if unit is None else unit.strip()


def _named(source: str, headers: Sequence[str],
           data: Sequence[Vector]) -> dict[str, tuple[str | None, Vector]]:
    out: dict[str, tuple[str | None, Vector]] = {}
    for header, values in zip(headers, data, strict=True):
        name, unit = _split_header(header)
        if name in out:
            raise LogError(source, name, "appears twice in the header")
        out[name] = (unit, values)
    return out


def _read_csv(source: str) -> dict[str, tuple[str | None, Vector]]:
    try:
        with open(source, newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise LogError(source, "", f"cannot read ({exc})") from None
    if not rows:
        raise LogError(source, "", "empty file (expected a header row and samples)")
    headers = [h.strip() for h in rows[0]]
    body = rows[1:]
    columns = [np.empty(len(body)) for _ in headers]
    for k, row in enumerate(body):
        if len(row) != len(headers):
            raise LogError(source, "", f"sample {k} has {len(row)} cells, the header "
                           f"{len(headers)}")
        for j, cell in enumerate(row):
            try:
                columns[j][k] = float(cell)
            except ValueError:
                name = _split_header(headers[j])[0]
                raise LogError(source, name, f"{cell!r} at sample {k} is not a "
                               "number") from None
    return _named(source, headers, columns)


def _read_parquet(source: str) -> dict[str, tuple[str | None, Vector]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(source)
    except (OSError, pa.ArrowException) as exc:
        raise LogError(source, "", f"cannot read as Parquet ({exc})") from None
    data = []
    for name, column in zip(table.column_names, table.columns, strict=True):
        if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
            raise LogError(source, _split_header(name)[0], f"type {column.type} (allowed: "
                           "numbers)")
        data.append(column.to_numpy(zero_copy_only=False).astype(float))  # nulls → NaN
    return _named(source, table.column_names, data)


def _read_rrd(source: str, schema: LogSchema) -> dict[str, tuple[str | None, Vector]]:
    from dtdc_twin import recording
    from dtdc_twin.errors import RecordingError

    entities = {"measured": recording.entity("measured"),
                "control": recording.entity("control")}
    if schema.pressure_truth is not None:
        entities["pressure"] = recording.entity(schema.pressure_truth[0])
    try:
        with recording.Reader(source) as reader:
            text = str(reader.static("/scenario", "TextDocument:text")[0])
            present = reader.components()
            series = {key: reader.series(name) for key, name in entities.items()
                      if name in present}
    except RecordingError as exc:
        raise LogError(source, "", str(exc).removeprefix(f"{source}: ")) from None
    except Exception as exc:  # rerun's own errors on a recording not written by dtdc-twin
        raise LogError(source, "", f"not a recording of a dtdc-twin run ({exc})") from None
    scenario = yaml.safe_load(text.strip().removeprefix("```yaml").removesuffix("```"))
    plant = scenario.get("plant", {}) if isinstance(scenario, dict) else {}
    if plant.get("kind") != schema.machine:
        raise LogError(source, "", f"a recording of a {plant.get('kind')} run (allowed: "
                       f"{schema.machine})")
    if plant.get("payload_changes"):
        raise LogError(source, "payload", "the payload changes during the run (allowed: one "
                       "payload per log)")
    for key in ("measured", "control"):
        if key not in series:
            raise LogError(source, key, f"missing: no series {entities[key]} in the recording")
    t, measured = series["measured"]
    t_u, control = series["control"]
    if t_u.shape != t.shape or np.any(t_u != t):
        raise LogError(source, "control", "not sampled at the times of the measurements")
    out: dict[str, tuple[str | None, Vector]] = {"time": ("s", t)}
    for group, values in ((schema.inputs, control), (schema.outputs, measured)):
        if values.ndim != 2 or values.shape[1] != len(group):
            raise LogError(source, group[0].name, f"{values.shape} values (allowed: "
                           f"{len(group)} channels)")
        for j, column in enumerate(group):
            out[column.name] = (column.unit, values[:, j])
    if schema.pressure is not None and schema.pressure_truth is not None \
            and "pressure" in series:
        t_p, pressure = series["pressure"]
        if t_p.shape == t.shape:
            _, index, factor = schema.pressure_truth
            out[schema.pressure.name] = (schema.pressure.unit, pressure[:, index] * factor)
    payload = float(plant.get("payload_mass", 0.0))
    out[schema.payload.name] = (schema.payload.unit, np.full(t.shape, payload))
    return out


def write(path: str | Path, log: MachineLog, schema: LogSchema) -> None:
    """Write a log as CSV or Parquet (by the suffix), the header in the documented form;
    atomically (an earlier file survives a failure)."""
    columns: dict[str, Vector] = {TIME.header: log.t}
    for group, values in ((schema.inputs, log.u), (schema.outputs, log.y)):
        for j, column in enumerate(group):
            columns[column.header] = values[:, j]
    if log.pressure is not None and schema.pressure is not None:
        columns[schema.pressure.header] = log.pressure
    if log.payload is not None:
        columns[schema.payload.header] = np.full(log.t.shape, log.payload)
    suffix = Path(path).suffix.lower()
    with atomic_path(path) as tmp:
        if suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table(columns), tmp)
        else:
            with tmp.open("w", newline="") as f:
                writer = csv.writer(f)
                writer.writerow(columns)
                for row in zip(*columns.values(), strict=True):
                    writer.writerow([repr(float(v)) for v in row])
