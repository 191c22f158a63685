"""The command line users run: summaries, exit codes, one-line errors, untouched outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dtdc_twin.cli import main
from tests.helpers import EXCAVATOR, FIRST_ORDER

BASE = FIRST_ORDER / "fig2_dt_tdc_T04.yaml"


def test_run_prints_the_summary_and_writes_the_recording(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs" / "fig2.rrd"
    assert main(["run", str(BASE), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split() == ["figure", "value", "unit"]
    assert lines[2].split() == ["status", "converged"]
    figures = {line.split()[0]: line.split()[1:] for line in lines[3:-1]}
    # every figure printed with its unit: x is dimensionless, u and its effort in 1/s
    assert all(len(cells) == 2 for cells in figures.values())
    units = {name: cells[1] for name, cells in figures.items()}
    assert units == {**{f"{f}_x": "1" for f in ("peak_error", "rms_error", "peak_error_after",
                                                "rms_error_after", "final_error")},
                     "control_peak_u": "1/s", "control_rms_u": "1/s", "sim_time": "s",
                     "wall_time": "s", "real_time_factor": "1"}
    assert figures["sim_time"] == ["8", "s"]
    assert lines[-1] == f"recording: {out}"
    assert out.stat().st_size > 1000


def test_run_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(BASE), "--no-record", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "converged"
    assert summary["sim_time"] == pytest.approx(8.0)
    assert summary["recording"] is None
    numbers = {k for k, v in summary.items() if isinstance(v, float)}
    assert numbers == set(summary["units"])  # every number has its unit, and only numbers
    assert summary["units"]["sim_time"] == "s" and summary["units"]["peak_error_x"] == "1"


def test_excavator_json_has_no_figure_mixing_units(capsys: pytest.CaptureFixture[str]) -> None:
    """The excavator's V_x, V_z [m/s] and Ω [rad/s] are judged apart; the tip speed error is
    the norm of V_x and V_z only."""
    assert main(["run", str(EXCAVATOR / "levelling_dt_tdc_0kg.yaml"), "--no-record", "--json",
                 "--set", "duration=3"]) == 0
    summary = json.loads(capsys.readouterr().out)
    units = summary["units"]
    assert units["peak_error_vx"] == units["peak_error_vz"] == "m/s"
    assert units["peak_error_omega"] == units["final_error_omega"] == "rad/s"
    assert units["peak_error_tip_speed"] == "m/s"
    assert units["control_peak_u_boom"] == "1" and units["peak_levelling_error"] == "m"
    assert "peak_error" not in summary  # no max over channels of different units
    vx, vz = summary["peak_error_vx"], summary["peak_error_vz"]
    assert max(vx, vz) <= summary["peak_error_tip_speed"] <= (vx**2 + vz**2) ** 0.5


def test_compare_table_headers_carry_the_units(capsys: pytest.CaptureFixture[str]) -> None:
    paths = [str(EXCAVATOR / n) for n in ("levelling_dt_tdc_0kg.yaml", "levelling_pi_0kg.yaml")]
    assert main(["compare", *paths, "--set", "duration=2"]) == 0
    header = capsys.readouterr().out.splitlines()[1]
    for column in ("peak_error_tip_speed [m/s]", "peak_error_omega [rad/s]",
                   "peak_levelling_error [m]", "rms_velocity_error_boom [m/s]"):
        assert column in header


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
    assert len(rows) == 5 and rows[0].startswith("key,period [s],controller.kind,status,"
                                                 "peak_error_x [1],")
    assert "control_peak_u [1/s]" in rows[0] and "wall_time [s]" in rows[0]
    header = table.splitlines()[1]
    assert header.split()[:4] == ["period", "[s]", "controller.kind", "status"]
    assert "peak_error_after_x [1]" in header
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
