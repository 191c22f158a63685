"""Logs a calibration reads: the documented format round-trips (CSV, Parquet), and every
malformed log is refused with one line naming the file and the column, exit code 2, before
anything is fitted or written."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.calibration import logs
from dtdc_twin.calibration.logs import LogError, MachineLog
from dtdc_twin.calibration.replay import machine_for
from dtdc_twin.cli import main
from dtdc_twin.paths import SCENARIOS_DIR

BASE = SCENARIOS_DIR / "excavator" / "hold_payload.yaml"
ARM = SCENARIOS_DIR / "two_link" / "calibration_pid.yaml"
HEADER = ["time [s]", "u_boom [1]", "u_stick [1]", "u_bucket [1]", "s_boom [m]",
          "s_stick [m]", "s_bucket [m]"]


def _rows(n: int = 11) -> list[list[str]]:
    t = np.arange(n) * 0.02
    return [[repr(float(x)), "0.0", "0.5", "0.0", "0.0477", "0.0383", "0.0343"] for x in t]


def _write(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _schema() -> logs.LogSchema:
    sc = scenario.load(BASE)
    return machine_for(sc, str(BASE)).schema(sc)


def test_a_log_round_trips_through_csv_and_parquet(tmp_path: Path) -> None:
    schema = _schema()
    t = np.arange(50) * 0.02
    u = np.clip(np.sin(np.outer(t, [1.0, 2.0, 3.0])), -1.0, 1.0)
    y = 0.04 + 0.001 * np.cos(np.outer(t, [1.0, 2.0, 3.0]))
    log = MachineLog("x", t, u, y, np.full(t.shape, 2.5e5), 0.2)
    for suffix in (".csv", ".parquet"):
        path = tmp_path / f"log{suffix}"
        logs.write(path, log, schema)
        back = logs.read(path, schema)
        for name in ("t", "u", "y", "pressure"):
            np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
        assert back.payload == 0.2 and back.period == pytest.approx(0.02)
    header = (tmp_path / "log.csv").read_text().splitlines()[0]
    assert header == ("time [s],u_boom [1],u_stick [1],u_bucket [1],s_boom [m],s_stick [m],"
                      "s_bucket [m],p_supply [Pa],payload [kg]")


def _drop(column: int) -> Callable[[list[str], list[list[str]]], tuple[list[str], list]]:
    return lambda h, r: ([c for i, c in enumerate(h) if i != column],
                         [[c for i, c in enumerate(row) if i != column] for row in r])


def _cell(row: int, column: int, value: str) -> Callable[..., tuple[list[str], list]]:
    def change(h: list[str], r: list[list[str]]) -> tuple[list[str], list]:
        r[row][column] = value
        return h, r
    return change


def _header(column: int, text: str) -> Callable[..., tuple[list[str], list]]:
    def change(h: list[str], r: list[list[str]]) -> tuple[list[str], list]:
        h[column] = text
        return h, r
    return change


#: (case, change of the valid log, column named, what the message says).
MALFORMED = [
    ("missing column", _drop(5), "s_stick", "missing"),
    ("non-monotonic time", _cell(4, 0, "0.05"), "time", "not increasing at sample 4"),
    ("duplicate time", _cell(4, 0, "0.06"), "time", "duplicate time at sample 4"),
    ("NaN", _cell(6, 4, "nan"), "s_boom", "not a finite number at sample 6"),
    ("not a number", _cell(2, 1, "open"), "u_boom", "'open' at sample 2 is not a number"),
    ("wrong unit", _header(4, "s_boom [mm]"), "s_boom", "unit 'mm' (allowed: m)"),
    ("no unit", _header(6, "s_bucket"), "s_bucket", "no unit in the header"),
    ("strokes in mm under [m]", lambda h, r: (h, [[*row[:4], "47.7", "38.3", "34.3"]
                                                  for row in r]),
     "s_boom", "outside the stroke range"),
    ("shorter than one period", lambda h, r: (h, r[:1]), "time",
     "a log must span at least one period"),
    ("command outside [-1, 1]", _cell(3, 2, "1.2"), "u_stick", "outside the PWM command range"),
    ("non-uniform sampling", _cell(10, 0, "0.25"), "time", "sampling not uniform"),
]


@pytest.mark.parametrize(("case", "change", "column", "message"), MALFORMED,
                         ids=[m[0] for m in MALFORMED])
def test_a_malformed_log_is_one_line_naming_file_and_column_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str,
        change: Callable[..., tuple[list[str], list]], column: str, message: str) -> None:
    header, rows = change(list(HEADER), _rows())
    path = _write(tmp_path / "machine.csv", header, rows)
    out = tmp_path / "calibrated.yaml"
    code = main(["calibrate", str(BASE), str(path), "--fit", "plant.hydraulics.pump_flow",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{path}: column {column}: " in err and message in err
    assert not out.exists() and not out.with_suffix(".png").exists()


def test_other_refusals_name_the_file(tmp_path: Path) -> None:
    schema = _schema()
    with pytest.raises(LogError, match=r"log\.txt: unknown log format '\.txt'"):
        logs.read(_write(tmp_path / "log.txt", HEADER, _rows()), schema)
    rows = [[*row, "0.1" if k < 5 else "0.2"] for k, row in enumerate(_rows())]
    with pytest.raises(LogError, match=r"column payload: changes from 0\.1 to 0\.2 kg at t = 0\.1"):
        logs.read(_write(tmp_path / "p.csv", [*HEADER, "payload [kg]"], rows), schema)
    fine = logs.read(_write(tmp_path / "a.csv", HEADER, _rows()), schema)
    other = _write(tmp_path / "b.csv", HEADER,
                   [[repr(k * 0.05), *row[1:]] for k, row in enumerate(_rows())])
    with pytest.raises(LogError, match=r"b\.csv: column time: period 0\.05 s, but .*a\.csv has "
                       "0.02 s"):
        logs.read_all([tmp_path / "a.csv", other], schema)
    assert fine.n_samples == 11


def test_a_period_the_twin_cannot_step_is_refused(tmp_path: Path) -> None:
    from dtdc_twin.calibration.fit import calibrate

    sc = scenario.load(BASE)
    machine = machine_for(sc, str(BASE))
    rows = [[repr(k * 0.0205), *row[1:]] for k, row in enumerate(_rows())]
    log = logs.read(_write(tmp_path / "odd.csv", HEADER, rows), machine.schema(sc))
    with pytest.raises(LogError, match=r"odd\.csv: column time: the log's period 0\.0205 s is "
                       "not an integer multiple of the twin's physics timestep 0.001 s"):
        calibrate(machine, sc, str(BASE), [log], [], ["plant.hydraulics.pump_flow"])


def test_bad_fit_keys_and_an_arm_log_of_the_excavator_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "machine.csv", HEADER, _rows())
    out = str(tmp_path / "c.yaml")
    assert main(["calibrate", str(BASE), str(path), "--fit", "plant.hydraulics.dead_zone.arm",
                 "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--fit: plant.hydraulics.dead_zone.arm: not a key the excavator twin can be fitted on"\
        in err and "plant.hydraulics.dead_zone[.boom|stick|bucket]" in err
    assert main(["calibrate", str(ARM), str(path), "--fit", "plant.joint_damping",
                 "--out", out]) == 2
    assert f"{path}: column tau1: missing" in capsys.readouterr().err
