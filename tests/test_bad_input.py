"""Bad input, one regression test per class found by fuzzing the command line: each is one
line on stderr naming the file (or the override) and what is allowed, exit code 2, no
traceback, no hang and no output touched."""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dtdc_twin
from dtdc_twin import scenario
from dtdc_twin.assemble import assemble
from dtdc_twin.cli import main
from dtdc_twin.output import atomic_path, transaction
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.sensors import SampledSensors
from dtdc_twin.simulation import run
from tests.helpers import FIRST_ORDER

S = FIRST_ORDER / "fig2_dt_tdc_T04.yaml"
CONTINUOUS = FIRST_ORDER / "fig1_continuous_tdc.yaml"
EXCAVATOR = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"
DEEP = "[" * 500 + "]" * 500
#: Where subprocesses find this package.
PACKAGE_ROOT = Path(dtdc_twin.__file__).resolve().parent.parent


def refused(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """Run the command in this process; it must be refused as bad input: the error line."""
    start = time.perf_counter()
    assert main(list(argv)) == 2
    assert time.perf_counter() - start < 20, "a refusal must not wait for a run"
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("dtdc-twin: error: ") and captured.err.count("\n") == 1
    assert "Traceback" not in captured.err and len(captured.err) <= 1100
    return captured.err


def subprocess_cli(*argv: str, cwd: Path | None = None, **kwargs: object
                   ) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_ROOT), "MUJOCO_GL": "disable"}
    return subprocess.run([sys.executable, "-m", "dtdc_twin.cli", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, check=False, timeout=120,
                          **kwargs)  # type: ignore[call-overload]


# 1. non-UTF-8 files, UTF-16, random bytes
@pytest.mark.parametrize("data", [b"name: caf\xe9\n", "name: x\n".encode("utf-16"),
                                  bytes(range(256))], ids=["latin-1", "utf-16", "bytes"])
def test_a_file_that_is_not_utf8_is_one_line(tmp_path: Path, data: bytes,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    assert "bad.yaml: not UTF-8 text: byte 0x" in refused(capsys, "check", str(path))


# 2. nesting of about 500 levels in a file, --set, --grid
def test_deep_nesting_is_refused_in_files_overrides_and_grids(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text(f"name: {DEEP}\n")
    assert "nested deeper than 32 levels" in refused(capsys, "check", str(path))
    assert "nested deeper than 32" in refused(capsys, "check", str(S), "--set", f"name={DEEP}")
    assert "--grid name=[[[" in refused(capsys, "sweep", str(S), "--grid", f"name={DEEP}")


# 3. ragged matrices
def test_a_ragged_gain_matrix_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    err = refused(capsys, "check", str(S), "--set", "controller.gain=[[1,2],[3]]")
    assert "controller.gain: must be a scalar or a square matrix" in err


# 4 and 15. what fails after a run fails at check: a final window of no sample, a run whose
# integration never ends
@pytest.mark.parametrize(("override", "message"), [
    ("metrics.final_window=1e-13", "metrics.final_window: must hold at least one sample: at "
     "least period (0.4 s), got 1e-13 s"),
    ("plant.max_step=1e-300", "plant.max_step: gives 8e+300 RK4 steps for the run (4e+299 per "
     "period; allowed: at most 1,000,000)"),
])
def test_what_would_fail_after_the_run_fails_at_check(
        override: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert message in refused(capsys, "check", str(S), "--set", override)


# 5. identify's settle and window
@pytest.mark.parametrize("option", [["--settle", "inf"], ["--settle", "1e300"],
                                    ["--window", "inf"], ["--window", "0"]])
def test_identify_bounds_its_experiment(option: list[str], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    err = refused(capsys, "identify", str(EXCAVATOR), "--out", str(tmp_path / "g.csv"),
                  *option)
    assert f"{option[0]}: must be" in err and "10 s" in err
    assert not list(tmp_path.iterdir())


# 6. what a scenario may ask for is bounded, the bound in the message
@pytest.mark.parametrize("delay", ["1e9", "1000"])
def test_the_continuous_tdc_delay_is_bounded(delay: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    err = refused(capsys, "check", str(CONTINUOUS), "--set", f"controller.delay={delay}")
    assert "allowed: at most 10,000 samples and at most the duration, 5 s" in err


# 7 and 10. output paths checked before anything runs
@pytest.mark.parametrize("where", ["/proc/x.rrd", "afile/x.rrd"])
def test_an_output_path_that_cannot_be_written_fails_before_the_run(
        where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "afile").write_text("a file")
    out = where if where.startswith("/") else str(tmp_path / where)
    err = refused(capsys, "run", str(CONTINUOUS), "--out", out)  # 10⁴ samples if it ran
    assert "--out" in err and ("cannot write in /proc" in err or "is not a folder" in err)


def test_report_refuses_a_folder_it_cannot_write(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert "--out /proc/rep: cannot write in /proc" in refused(capsys, "report", "--out",
                                                               "/proc/rep")
    (tmp_path / "file").write_text("")
    assert "not a folder" in refused(capsys, "report", "--out", str(tmp_path / "file"))


# 8. a full disk: the write fails with one line and the earlier file survives
def _small_file_limit() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


@pytest.mark.parametrize("option", ["--out", "--png"])
def test_a_full_disk_keeps_the_earlier_file(option: str, tmp_path: Path) -> None:
    out = tmp_path / ("old.rrd" if option == "--out" else "old.png")
    out.write_bytes(b"earlier")
    argv = ["--out", str(out)] if option == "--out" else ["--no-record", "--png", str(out)]
    result = subprocess_cli("run", str(S), *argv, preexec_fn=_small_file_limit)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "cannot write" in result.stderr
    assert out.read_bytes() == b"earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


# 9. --spawn with a display: a viewer that cannot start fails the command before the run
def test_a_viewer_that_cannot_start_is_one_line_before_the_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    viewer = tmp_path / "bin" / "rerun"  # stands for a viewer without usable graphics
    viewer.parent.mkdir()
    viewer.write_text("#!/bin/sh\necho 'Error: app creation error: no adapter' >&2\nexit 1\n")
    viewer.chmod(0o755)
    monkeypatch.setenv("PATH", f"{viewer.parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("DISPLAY", ":99")
    out = tmp_path / "run.rrd"
    err = refused(capsys, "run", str(S), "--spawn", "--out", str(out))
    assert "--spawn: the Rerun viewer could not start (exit code 1): Error: app creation" in err
    assert not out.exists()


# 11. a results table that cannot be read
@pytest.mark.parametrize("content", [b"key,status\n\xff\xfe,ok\n",
                                     b"key,status\nabc," + b"x" * 200_000 + b"\n"],
                         ids=["not-utf8", "huge-field"])
def test_an_unreadable_results_table_is_one_line_and_kept(
        content: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "results.csv").write_bytes(content)
    err = refused(capsys, "sweep", str(S), "--grid", "period=0.2,0.4", "--jobs", "1",
                  "--out", str(tmp_path))
    assert "results.csv" in err and ("not UTF-8" in err or "field larger" in err)
    assert (tmp_path / "results.csv").read_bytes() == content


# 12. names that cannot name a file
@pytest.mark.parametrize("name", ['"a\\0b"', "x" * 300, "../../x", ".hidden"])
def test_a_name_that_is_not_a_file_name_is_refused_at_check(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert "name: must be a file name" in refused(capsys, "run", str(S), "--set",
                                                  f"name={name}")
    assert not list(tmp_path.iterdir())


# 13. files that are not regular files, read without blocking
def test_devices_and_fifos_are_refused_without_reading(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo), str(tmp_path)):
        assert "cannot read file (" in refused(capsys, "check", path)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (1 << 20 + 1))
    assert "file too large (allowed: at most 1,048,576 bytes)" in refused(capsys, "check",
                                                                          str(big))
    err = refused(capsys, "check", str(EXCAVATOR), "--set", "controller.characteristic=/dev/zero")
    assert "controller.characteristic: /dev/zero: cannot read file (not a regular file" in err


# 14. alias bombs: refused before anything walks them, in a short message
def _bomb(levels: int) -> str:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    return "\n".join(lines)


@pytest.mark.parametrize("key", ["name", "period", "inputs"])
def test_an_alias_bomb_is_refused_quickly(key: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    text = S.read_text()
    path = tmp_path / "bomb.yaml"
    path.write_text(f"{_bomb(9)}\n" + "\n".join(
        f"{key}: *a8" if line.startswith(f"{key}:") else line for line in text.splitlines()
        if not line.startswith("  x:") or key != "inputs"))
    assert "expands to more than 100,000 values" in refused(capsys, "check", str(path))
    bomb8 = _bomb(8).replace("\n", ", ").replace(": ", "=", 1)
    assert "not" in refused(capsys, "check", str(S), "--set", f"name={{{bomb8}}}")


# 16. a failed command touches no output: outputs are renamed together at its end
def test_a_failing_png_leaves_the_earlier_recording(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.rrd"
    out.write_bytes(b"earlier")
    assert "--png /proc/fig.png" in refused(capsys, "run", str(S), "--out", str(out),
                                           "--png", "/proc/fig.png")
    assert out.read_bytes() == b"earlier"


def test_outputs_of_a_failed_transaction_are_not_renamed(tmp_path: Path) -> None:
    first, second = tmp_path / "a.csv", tmp_path / "new" / "b.csv"
    first.write_text("earlier")
    with pytest.raises(RuntimeError), transaction():
        for path in (first, second):
            with atomic_path(path) as tmp:
                tmp.write_text("new")
        raise RuntimeError("the command fails after writing both")
    assert first.read_text() == "earlier" and not second.parent.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
    with transaction():
        for path in (first, second):
            with atomic_path(path) as tmp:
                tmp.write_text("new")
        assert first.read_text() == "earlier"  # renamed at the end, together
    assert first.read_text() == second.read_text() == "new"


# 17. non-finite measurements end a run as diverged, and such a quantization fails at check
def test_non_finite_measurements_are_a_divergence(capsys: pytest.CaptureFixture[str]) -> None:
    err = refused(capsys, "check", str(EXCAVATOR), "--set", "sensors.quantization=5e-324")
    assert "sensors.quantization: must be 0 (none) or at least 1e-12" in err
    simulation = assemble(scenario.load(S))
    overflowing = dataclasses.replace(simulation, sensors=SampledSensors([0.0], [5e-324], [0]))
    trajectory = run(overflowing)
    assert trajectory.status == "diverged" and trajectory.diverged_at is not None
    assert trajectory.reason == "the measurement or the tracking error is not finite"


# 18. sweep workers end when the process that started them is killed
def test_sweep_workers_exit_when_their_parent_is_killed(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_ROOT), "MUJOCO_GL": "disable"}
    parent = subprocess.Popen(
        [sys.executable, "-m", "dtdc_twin.cli", "sweep", str(S), "--set", "duration=4000",
         "--set", "metrics.max_abs_error=100", "--grid", "period=0.2,0.4", "--jobs", "2"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 3:  # fork server + 2 workers
            workers = _descendants(parent.pid)
            time.sleep(0.2)
        assert len(workers) >= 3, "the sweep never started its workers"
        time.sleep(1.0)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_running(p) for p in workers):
            time.sleep(0.2)
        assert not [p for p in workers if _running(p)]
    finally:
        parent.kill()


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = [], list(children.get(pid, []))
    while todo:
        child = todo.pop()
        out.append(child)
        todo += children.get(child, [])
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


# 19. strict JSON: a run gone non-finite has nulls, and its status says why
def test_json_output_is_strict(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(FIRST_ORDER / "fig1_naive_tdc.yaml"), "--no-record", "--json",
                 "--set", "plant.x0=1e307", "--set", "metrics.max_abs_error=1e308"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert summary["status"].startswith(("diverged at t = ", "failed at t = "))
    assert summary["rms_error_x"] is None and summary["control_rms_u"] is None  # overflowed
    assert captured.err == ""


# 20. a killed write's temporary is removed on the next write of that name
def test_stale_temporaries_are_removed_on_the_next_write(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = [tmp_path / f".run.rrd.{dead.stdout.strip()}.tmp",
             tmp_path / f".run.rrd.{dead.stdout.strip()}.3.tmp"]
    live = tmp_path / f".run.rrd.{os.getppid()}.0.tmp"  # a running process's: kept
    for path in (*stale, live):
        path.write_bytes(b"partial")
    assert main(["run", str(S), "--out", str(tmp_path / "run.rrd")]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "run.rrd"])


# Questionable acceptances, decided strict
@pytest.mark.parametrize(("override", "message"), [
    ("duration=true", "duration: must be a time as a number in s or with a unit (e.g. '20 ms'), "
     "got True"),
    ("period='0.02'", "period: '0.02' is a string without a unit: expected a time as a number "
     "in s or with a unit (e.g. '20 ms'), a number without quotes"),
    ("plant.x0=true", "plant.x0: must be a dimensionless number as a number in 1 or with a "
     "unit (e.g. '20 %'), got True"),
    ("controller.gain=[[true]]", "controller.gain: must be a valid number, got [[True]]"),
    ("seed=1.0", "seed: must be a valid integer, got 1.0"),
    ("metrics.transient=8", "metrics.transient: must end before the run does (duration 8 s), "
     "got 8 s"),
    ("uncertainty=[{key: plant.mass, kind: uniform, low: 0, high: 1}]",
     "uncertainty.0.key: 'plant.mass' cannot be drawn: plant.mass: unknown key in plant"),
    ("duration=7.9", "duration: must be a whole number of periods (0.4 s), got 19.75 periods: "
     "e.g. 7.6 or 8 s"),
])
def test_questionable_values_are_refused(override: str, message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert f"--set {override}: {message}" in refused(capsys, "check", str(S), "--set",
                                                     override)


def test_duplicate_keys_and_an_empty_characteristic_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "twice.yaml"
    path.write_text(S.read_text() + "period: 0.2\n")
    assert "twice.yaml: not accepted YAML: key 'period' given twice" in refused(
        capsys, "check", str(path))
    assert "controller.characteristic: must have at least 1 character" in refused(
        capsys, "check", str(EXCAVATOR), "--set", 'controller.characteristic=""')


# found by the property test: a force that makes MuJoCo unstable (it resets the simulation)
def test_a_simulation_mujoco_finds_unstable_diverges_alone_and_quietly(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capfd: pytest.CaptureFixture[str]) -> None:
    from dtdc_twin.assemble import simulate_batch

    monkeypatch.chdir(tmp_path)
    base = scenario.load(EXCAVATOR, ["duration=0.4", "metrics.final_window=0.2"])
    pushed = scenario.with_overrides(base, ["plant.tip_force={x: {kind: constant, "
                                            "value: 1e9}}"], "f")
    alone = simulate_batch([base])[0]
    unstable, = simulate_batch([pushed])
    assert unstable.status == "diverged" and unstable.diverged_at == pytest.approx(0.02)
    again, _ = simulate_batch([base, pushed])
    for name in alone.series:  # run beside an unstable one, a stable run is unaffected
        np.testing.assert_array_equal(again[name], alone[name])
    assert capfd.readouterr().err == "" and not list(tmp_path.iterdir())  # no MUJOCO_LOG.TXT
