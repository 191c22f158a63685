"""The example user package `examples/sliding_mode`, installed by pip into a throw-away
folder put on PYTHONPATH (a real install: pip builds its wheel, and its entry point is found
by `importlib.metadata` like any installed package's), then run through the commands a user
runs: check, run, sweep (worker processes), robustness, and the one-line CI test."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = REPO_ROOT / "examples" / "sliding_mode"
SCENARIO = EXAMPLE / "scenarios" / "steps_sliding_mode_0kg.yaml"


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    target = tmp_path_factory.mktemp("site")
    source = tmp_path_factory.mktemp("src") / EXAMPLE.name  # the build writes beside it
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--no-index", "--target", str(target), str(source)],
                   check=True, capture_output=True, env={**os.environ, "PIP_NO_CACHE_DIR": "1"})
    return {**os.environ, "MUJOCO_GL": "disable",
            "PYTHONPATH": os.pathsep.join([str(target), str(REPO_ROOT)])}


def cli(env: dict[str, str], cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "dtdc_twin.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, check=False, timeout=600)


def test_check_and_run(env: dict[str, str], tmp_path: Path) -> None:
    done = cli(env, tmp_path, "check", str(SCENARIO))
    assert done.returncode == 0, done.stderr
    assert done.stdout == (f"ok: {SCENARIO} (steps_sliding_mode_0kg: sliding_mode on "
                           "two_link_arm, T = 0.05 s, 240 samples)\n")
    done = cli(env, tmp_path, "run", str(SCENARIO), "--out", "smc.rrd", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["status"] == "converged"
    assert max(summary["peak_error_q1"], summary["peak_error_q2"]) < 0.01  # at 0 kg
    assert summary["units"]["peak_error_q1"] == summary["units"]["peak_error_q2"] == "rad"
    assert (tmp_path / "smc.rrd").stat().st_size > 0
    done = cli(env, tmp_path, "check", str(SCENARIO), "--set", "controller.eta=-1")
    assert (done.returncode, done.stderr) == (2, "dtdc-twin: error: --set controller.eta=-1: "
                                                 "controller.eta: must be greater than 0\n")


def test_sweep_on_worker_processes(env: dict[str, str], tmp_path: Path) -> None:
    done = cli(env, tmp_path, "sweep", str(SCENARIO), "--grid", "plant.payload_mass=0,300",
               "--grid", "controller.eta=10,20", "--jobs", "2", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    rows = result["rows"]
    assert result["units"]["plant.payload_mass"] == "kg"
    assert [(r["plant.payload_mass"], r["controller.eta"]) for r in rows] == [
        (0, 10), (0, 20), (300, 10), (300, 20)]
    assert all(r["status"] == "converged" for r in rows)
    assert rows[2]["peak_error_q2"] > rows[0]["peak_error_q2"]  # the payload shows


def test_robustness_command(env: dict[str, str], tmp_path: Path) -> None:
    done = cli(env, tmp_path, "robustness", str(SCENARIO), "--payloads", "0,100,300,600,1000",
               "--bound", "peak_error_rad=0.08", "--bound", "peak_error_ratio@300=3.5")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == ("robustness of steps_sliding_mode_0kg: sliding_mode on two_link_arm, "
                        "T = 0.05 s, errors after t = 3 s")
    assert lines[1].split() == ["payload", "[kg]", "peak_error_rad", "[rad]",
                                "peak_error_ratio", "[1]", "status"]
    assert [line.split()[0] for line in lines[3:8]] == ["0", "100", "300", "600", "1000"]
    assert lines[-1] == "robustness: ok, 2 bounds held at 5 payloads"
    done = cli(env, tmp_path, "robustness", str(SCENARIO), "--payloads", "0,1000",
               "--bound", "peak_error_rad=0.05")
    assert done.returncode == 1
    assert "EXCEEDED" in done.stdout
    assert done.stdout.splitlines()[-1] == "robustness: FAILED, 1 of 1 bounds exceeded"
    done = cli(env, tmp_path, "robustness", str(SCENARIO), "--bound", "peak_error_deg=1")
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("dtdc-twin: error: --bound peak_error_deg=1: unknown bound "
                                  "'peak_error_deg' (allowed: peak_error_q1_rad, ")


def test_the_one_line_ci_test(env: dict[str, str], tmp_path: Path) -> None:
    (tmp_path / "test_my_law.py").write_text(textwrap.dedent(f"""
        from dtdc_twin.robustness import assert_robust

        def test_payload_robustness():
            assert_robust({str(SCENARIO)!r}, {{"peak_error_rad": 0.08}})

        def test_too_tight():
            assert_robust({str(SCENARIO)!r}, {{"peak_error_rad": 0.05}}, payloads=[0, 1000])
        """))
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "test_my_law.py"], env=env, cwd=tmp_path, capture_output=True,
                          text=True, check=False, timeout=600)
    assert done.returncode == 1, done.stdout
    assert "1 failed, 1 passed" in done.stdout
    assert "peak_error_rad  0.05 rad" in done.stdout and "EXCEEDED" in done.stdout
