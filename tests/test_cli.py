"""The command line users run: summaries, exit codes, one-line errors, untouched outputs."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate
from dtdc_twin.cli import main
from dtdc_twin.sweep import parse_grid, parse_uncertain, plan
from tests.helpers import EXCAVATOR, FIRST_ORDER

BASE = FIRST_ORDER / "fig2_dt_tdc_T04.yaml"
CONTINUOUS = FIRST_ORDER / "fig1_continuous_tdc.yaml"
LEVELLING = EXCAVATOR / "levelling_dt_tdc_0kg.yaml"
PNG = b"\x89PNG\r\n\x1a\n"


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


def test_list_elements_are_addressed_one_by_one_from_the_type_default() -> None:
    from dtdc_twin.machines.excavator import hydraulic_params
    from dtdc_twin.machines.excavator.hydraulics import HydraulicParams

    default = HydraulicParams().dead_zone
    sc = scenario.load(LEVELLING, ["plant.hydraulics.dead_zone[1]=0.3"])
    assert sc.plant.hydraulics["dead_zone"] == (default[0], 0.3, default[2])
    broadcast = scenario.load(LEVELLING, ["plant.hydraulics.dead_zone=0.1"])
    assert hydraulic_params(broadcast.plant, "f").dead_zone == (0.1, 0.1, 0.1)
    grid = plan(scenario.load(LEVELLING), parse_grid(["plant.hydraulics.dead_zone[0]=0.1,0.3"]),
                "f")
    assert [t.scenario.plant.hydraulics["dead_zone"][0] for t in grid] == [0.1, 0.3]
    drawn = plan(scenario.load(LEVELLING), {}, "f", samples=2,
                 uncertain=parse_uncertain(["plant.hydraulics.dead_zone[2]=uniform:0.2:0.3"]))
    assert all(0.2 <= t.scenario.plant.hydraulics["dead_zone"][2] <= 0.3 for t in drawn)


@pytest.mark.parametrize(("override", "message"), [
    ("plant.hydraulics.dead_zone=[0.1, 0.2]", "plant.hydraulics.dead_zone: needs 3 values "
     "(one per valve: boom, stick, bucket) or one for all, got 2"),
    ("plant.hydraulics.dead_zone[3]=0.1", "plant.hydraulics.dead_zone.3: index out of range "
     "(allowed: 0 … 2)"),
    ("plant.q0[0]=0.1", "plant.q0: is not set, so it has no element [0]: give the whole list"),
    ("plant.payload_mass[0]=1", "plant.payload_mass: is not a list, it has no element [0]"),
])
def test_element_errors_name_the_override(override: str, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(LEVELLING), "--set", override]) == 2
    assert capsys.readouterr().err == f"dtdc-twin: error: --set {override}: {message}\n"


def test_an_unknown_key_names_the_override(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(BASE), "--set", "nonexistent.key=3"]) == 2
    assert capsys.readouterr().err.startswith(
        "dtdc-twin: error: --set nonexistent.key=3: nonexistent: unknown key (allowed: name,")


def test_identify_writes_under_runs_unless_told(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["identify", str(LEVELLING), "--points", "5", "--settle", "0.1",
                 "--window", "0.04"]) == 0
    written = tmp_path / "runs" / "levelling_dt_tdc_0kg_characteristic.csv"
    assert f"valve characteristic: {written.relative_to(tmp_path)}" in capsys.readouterr().out
    assert written.read_text().startswith("u,v_boom,v_stick,v_bucket")


@pytest.mark.parametrize("argv", [["--help"], ["run", str(BASE), "--no-record"]])
def test_help_and_an_unrecorded_run_import_neither_rerun_nor_matplotlib(argv: list[str]) -> None:
    code = ("import sys\nfrom dtdc_twin.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('rerun', 'matplotlib') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True,
                            text=True, check=True)
    assert result.stdout.splitlines()[-1] == "[]"


@pytest.mark.parametrize("command", ["run", "compare", "check", "sweep", "identify", "report"])
def test_every_positional_has_help_and_defaults_are_shown(
        command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    positional = text.partition("positional arguments:")[2].partition("options:")[0]
    assert command == "report" or ("scenario" in positional and (
        "YAML" in positional or "excavator scenario" in positional))
    defaults = {"sweep": ["--seed SEED seed of the samples' generator (default: 0)"],
                "identify": ["(default: 41)", "(default: 0.3)", "(default: runs/<name>_"],
                "report": ["(default: docs/figures)"], "run": ["(default: runs/<name>.rrd)"]}
    for expected in defaults.get(command, []):
        assert expected in text


def test_a_long_run_shows_progress_on_a_terminal() -> None:
    import fcntl
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()  # stderr is a terminal; the run takes about 2 s
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    child = subprocess.Popen([sys.executable, "-m", "dtdc_twin.cli", "run", str(CONTINUOUS),
                              "--no-record"], stderr=follower, stdout=subprocess.PIPE)
    os.close(follower)
    shown = b""
    try:
        with contextlib.suppress(OSError):  # EIO once the child has closed the terminal
            while chunk := os.read(leader, 65536):
                shown += chunk
        out, _ = child.communicate(timeout=120)
    finally:
        os.close(leader)
        child.kill()
    assert b"sample" in shown and b"%" in shown
    assert b"converged" in out


def test_sweep_plot_scales_follow_the_data() -> None:
    from dtdc_twin.plots import _scale

    assert _scale([0.0, 0.2]) == "linear"  # a zero stays on the plot
    assert _scale([0.1, 0.2, 0.4]) == "linear"
    assert _scale([0.01, 0.1, 2.0]) == "log"
    assert _scale([-1.0, 5.0]) == "linear"


def test_a_zero_grid_value_is_a_plotted_point(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    from dtdc_twin.plots import plot_sweep

    rows = [{"plant.x0": x, "status": "converged", "peak_error": 0.1 + x, "sample": i}
            for x in (0.0, 0.2) for i in range(3)]
    rows[1]["peak_error"] = 0.3
    shown: list[Any] = []
    original = plt.close
    plt.close = lambda fig: shown.append(fig)  # type: ignore[assignment,misc]
    try:
        plot_sweep(rows, "plant.x0", "peak_error", None, tmp_path / "p.png", "t")
    finally:
        plt.close = original  # type: ignore[assignment]
    ax = shown[0].axes[0]
    assert ax.get_xscale() == "linear" and list(ax.lines[0].get_xdata()) == [0.0, 0.2]
    assert len(ax.collections) == 1  # the band of the samples' spread
    assert (tmp_path / "p.png").read_bytes()[:8] == PNG


def test_a_first_overshoot_within_the_transient_is_no_divergence() -> None:
    """The naive law at T = 0.4 s overshoots 1.009 at t = 0.8 s, inside the 1.5 s
    transient; its oscillation grows from then on and leaves the bound 1 at t = 2.8 s."""
    sc = scenario.load(FIRST_ORDER / "fig1_naive_tdc.yaml", ["period=0.4", "duration=16"])
    trajectory = simulate(sc)
    assert trajectory.status == "diverged" and trajectory.diverged_at == pytest.approx(2.8)
    error = np.abs(trajectory["error"][:, 0])
    assert error[trajectory.t <= sc.metrics.transient].max() > sc.metrics.max_abs_error
    dt_tdc = simulate(scenario.load(FIRST_ORDER / "fig2_dt_tdc_T04.yaml",
                                    ["period=2.0", "duration=20", "metrics.transient=3",
                                     "metrics.max_abs_error=1", "metrics.final_window=2"]))
    assert dt_tdc.diverged_at is None  # its first sample's error, 1.23, is in the transient
