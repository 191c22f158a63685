"""The command line users run: summaries, exit codes, one-line errors, untouched outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dtdc_twin.cli import main
from tests.helpers import FIRST_ORDER

BASE = FIRST_ORDER / "fig2_dt_tdc_T04.yaml"


def test_run_prints_the_summary_and_writes_the_recording(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs" / "fig2.rrd"
    assert main(["run", str(BASE), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for label in ("status", "converged", "peak error after", "rms error", "final error",
                  "control rms", "sim time", "wall time", "real time factor"):
        assert label in text
    assert out.stat().st_size > 1000


def test_run_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(BASE), "--no-record", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "converged"
    assert summary["sim_time"] == pytest.approx(8.0)
    assert summary["recording"] is None


def test_bad_scenario_is_one_line_exit_2_and_leaves_outputs_alone(tmp_path: Path) -> None:
    out = tmp_path / "keep.rrd"
    out.write_bytes(b"earlier")
    result = subprocess.run(
        [sys.executable, "-m", "dtdc_twin.cli", "run", str(BASE), "--out", str(out),
         "--set", "controller.kind=lqr"], capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1
    assert "controller.kind: unknown kind 'lqr'" in result.stderr
    assert "Traceback" not in result.stderr
    assert out.read_bytes() == b"earlier"


def test_bad_output_path_fails_before_running(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(BASE), "--out", str(tmp_path / "x.txt")]) == 2
    assert "--out" in capsys.readouterr().err and not (tmp_path / "x.txt").exists()


def test_check_validates_without_running(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(BASE), str(FIRST_ORDER / "fig1_naive_tdc.yaml")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all(line.startswith("ok: ") for line in lines)
    assert main(["check", str(BASE), "--set", "period=0"]) == 2


def test_sweep_table_csv_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv_path, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    assert main(["sweep", str(BASE), "--grid", "period=0.05,0.2",
                 "--grid", "controller.kind=dt_tdc,naive_tdc", "--set", "duration=12",
                 "--set", "metrics.max_abs_error=1.0",
                 "--csv", str(csv_path), "--png", str(png)]) == 0
    table = capsys.readouterr().out
    assert table.count("converged") >= 2 and "diverged at t =" in table
    rows = csv_path.read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("key,period,controller.kind,status")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_with_a_bad_grid_key_runs_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", str(BASE), "--grid", "perod=0.1,0.2"]) == 2
    assert "perod: unknown key" in capsys.readouterr().err


def test_spawn_without_a_display_is_a_clear_error(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert main(["run", str(BASE), "--spawn", "--no-record"]) == 2
    assert "--spawn: no display" in capsys.readouterr().err
