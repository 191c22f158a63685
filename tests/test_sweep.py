"""Sweeps: parallel and Dask rows equal the serial ones, seeded Monte-Carlo draws, failures
as rows, one-line errors before anything runs, resuming from results.csv, Ctrl-C."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin import sweep as sweep_module
from dtdc_twin.cli import main
from dtdc_twin.controllers.dt_tdc import DiscreteTDC
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.scenario import with_overrides
from dtdc_twin.simulation import Simulation
from dtdc_twin.sweep import parse_uncertain, plan, read_rows, sweep
from tests.helpers import FIRST_ORDER

BASE = FIRST_ORDER / "fig2_dt_tdc_T04.yaml"
SOURCE = str(BASE)
SHORT = ["metrics.max_abs_error=1"]
SC = scenario.load(BASE, SHORT)
#: DT-TDC converges at both periods, the naive law diverges at both.
GRID = {"period": [0.2, 0.4], "controller.kind": ["dt_tdc", "naive_tdc"]}
UNCERTAIN = parse_uncertain(["plant.x0=uniform:-0.5:0.5", "controller.gain=normal:0.1:0.05"])
PNG = b"\x89PNG\r\n\x1a\n"


def _timeless(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The rows by key, without the wall-clock columns."""
    return {r["key"]: {k: v for k, v in r.items() if k not in ("wall_time", "real_time_factor")}
            for r in rows}


def _count_runs(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """Record the period of every run made in this process (``jobs=1``)."""
    calls: list[float] = []
    real = sweep_module.run_batch

    def counted(simulation: Simulation, *args: Any, **kwargs: Any) -> Any:
        calls.extend([simulation.period] * simulation.n)
        return real(simulation, *args, **kwargs)
    monkeypatch.setattr(sweep_module, "run_batch", counted)
    return calls


def test_parallel_rows_equal_the_serial_rows_in_grid_order() -> None:
    serial = sweep(SC, GRID, SOURCE, jobs=1)
    parallel = sweep(SC, GRID, SOURCE, jobs=2)
    assert [r["key"] for r in parallel] == [r["key"] for r in serial]
    assert _timeless(parallel) == _timeless(serial)
    assert [r["status"].split(" at ")[0] for r in serial] == ["converged", "diverged"] * 2


def test_a_dask_cluster_on_loopback_gives_the_serial_rows() -> None:
    from distributed import LocalCluster

    with LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                      dashboard_address=None,  # its health routes still serve: on loopback
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        rows = sweep(SC, GRID, SOURCE, scheduler=cluster.scheduler_address)
    assert _timeless(rows) == _timeless(sweep(SC, GRID, SOURCE))


def test_monte_carlo_draws_are_seeded_and_within_their_bounds() -> None:
    def draws(seed: int) -> list[dict[str, Any]]:
        tasks = plan(SC, {"period": [0.2, 0.4]}, SOURCE, samples=50, seed=seed,
                     uncertain=UNCERTAIN)
        for t in tasks:
            assert t.scenario.plant.x0 == t.point["plant.x0"]
            assert t.scenario.period == t.point["period"]
        return [t.point for t in tasks]
    points = draws(3)
    assert points == draws(3) and points != draws(4)
    assert [p["sample"] for p in points] == [*range(50)] * 2
    x0, gain = (np.array([p[k] for p in points]) for k in ("plant.x0", "controller.gain"))
    assert np.all(np.abs(x0) <= 0.5) and np.std(x0) > 0.2
    assert abs(np.mean(gain) - 0.1) < 0.03 and 0.03 < np.std(gain) < 0.07
    assert points[57] == points[7] | {"period": 0.4}  # sample i: the same draws at every point


def test_the_command_line_uncertainty_replaces_the_scenarios_own() -> None:
    declared = with_overrides(SC, ["uncertainty=[{key: plant.x0, kind: uniform, low: 2, "
                                   "high: 3}]"], SOURCE)
    own = plan(declared, {}, SOURCE, samples=5)
    assert all(2 <= t.point["plant.x0"] <= 3 for t in own)
    replaced = plan(declared, {}, SOURCE, samples=5, uncertain=UNCERTAIN)
    assert all(abs(t.point["plant.x0"]) <= 0.5 for t in replaced)


@pytest.mark.parametrize(("args", "message"), [
    (["--samples", "2", "--uncertain", "plant.x0=triangular:0:1"],
     "--uncertain plant.x0=triangular:0:1: expected key.path=uniform:LOW:HIGH or "
     "key.path=normal:MEAN:STD"),
    (["--samples", "2", "--uncertain", "plant.x0=uniform:1:0"],
     "--uncertain plant.x0=uniform:1:0: high (0.0) must not be below low (1.0)"),
    (["--samples", "2", "--uncertain", "plant.x00=uniform:0:1"], "plant.x00: unknown key"),
    (["--grid", "perod=0.1,0.2"], "--grid perod=0.1: perod: unknown key"),
    (["--grid", "period=0.1,-0.2"], "--grid period=-0.2: period:"),
    (["--grid", "period=0.1,0.1"], "--grid: a value repeats"),
    (["--grid", "period=0.1", "--uncertain", "plant.x0=uniform:0:1"],
     "--uncertain: needs --samples N"),
    (["--seed", "1"], "sweep: nothing to sweep"),
    (["--samples", "2"], "--samples: nothing to draw"),
    (["--grid", "plant.x0=0,1", "--samples", "2", "--uncertain", "plant.x0=uniform:0:1"],
     "--grid: plant.x0: is also drawn as an uncertainty"),
    (["--grid", "period=0.1", "--record"], "--record: needs --out DIR"),
])
def test_bad_input_is_one_line_before_anything_runs(
        args: list[str], message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    calls = _count_runs(monkeypatch)
    out = tmp_path / "out"
    extra = [] if "--record" in args else ["--out", str(out)]
    assert main(["sweep", str(BASE), *args, "--jobs", "1", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtdc-twin: error: ") and message in err and err.count("\n") == 1
    assert calls == [] and not out.exists()


def test_failing_and_diverging_runs_become_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    real = sweep_module.run_batch

    def flaky(simulation: Simulation, *args: Any, **kwargs: Any) -> Any:
        if simulation.period == 0.2 and isinstance(simulation.controller, DiscreteTDC):
            raise FloatingPointError("overflow\nin the plant")
        return real(simulation, *args, **kwargs)
    monkeypatch.setattr(sweep_module, "run_batch", flaky)
    rows = sweep(SC, GRID, SOURCE)
    assert rows[0]["status"] == "error: FloatingPointError: overflow in the plant"
    assert "peak_error_x" not in rows[0] and rows[0]["period"] == 0.2
    assert rows[1]["status"].startswith("diverged at t = ") and rows[1]["peak_error_x"] > 1
    assert rows[2]["status"] == "converged"


def test_a_rerun_into_the_same_folder_resumes(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _count_runs(monkeypatch)
    first = sweep(SC, GRID, SOURCE, out=tmp_path)
    assert len(calls) == 4
    assert sweep(SC, GRID, SOURCE, out=tmp_path) == first  # nothing runs, exact round trip
    assert len(calls) == 4
    path = tmp_path / "results.csv"
    text = path.read_text()
    path.write_text(text[: text.rstrip().rfind("\n") + 20])  # the last row cut by a kill
    assert _timeless(sweep(SC, GRID, SOURCE, out=tmp_path)) == _timeless(first)
    assert calls[4:] == [0.4]
    sweep(SC, GRID | {"period": [0.2, 0.4, 0.8]}, SOURCE, out=tmp_path)
    assert calls[5:] == [0.8, 0.8]
    assert len(read_rows(path)[1]) == 6


def test_ctrl_c_keeps_the_finished_rows_and_exits_130(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    real = sweep_module.run_batch
    calls = []

    def interrupted(simulation: Simulation, *args: Any, **kwargs: Any) -> Any:
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(simulation)
        return real(simulation, *args, **kwargs)
    monkeypatch.setattr(sweep_module, "run_batch", interrupted)
    out = tmp_path / "out"
    assert main(["sweep", str(BASE), "--grid", "period=0.1,0.2,0.4", "--jobs", "1",
                 "--out", str(out), *(a for s in SHORT for a in ("--set", s))]) == 130
    err = capsys.readouterr().err
    assert err.endswith(f"dtdc-twin: interrupted; the finished runs are in "
                        f"{out / 'results.csv'}\n")
    assert [r["period"] for r in read_rows(out / "results.csv")[1].values()] == [0.1, 0.2]


def test_the_command_line_writes_results_a_heat_map_and_recordings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep"
    args = ["sweep", str(BASE), "--grid", "period=0.2,0.4", "--grid", "plant.x0=0,0.2",
            "--samples", "2", "--uncertain", "controller.gain=uniform:0:0.2",
            "--set", "duration=4", "--jobs", "2", "--out", str(out), "--record"]
    assert main(args) == 0
    captured = capsys.readouterr()
    fields, rows = read_rows(out / "results.csv")
    assert fields[:6] == ["key", "period", "plant.x0", "sample", "controller.gain", "status"]
    assert len(rows) == 8 and "peak_error_after_x" in fields  # the default --metric
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["key", "period [s]", "plant.x0 [1]", "sample", "controller.gain",
                          "status"]
    assert (out / "peak_error_after_x.png").read_bytes()[:8] == PNG
    assert sorted(p.stem for p in (out / "runs").glob("*.rrd")) == sorted(rows)
    table = captured.out.splitlines()
    assert "over the samples of each point" in table[0] and len(table) == 3 + 4
    assert captured.err == ""  # the progress bar is drawn on a terminal only
    assert main(args) == 0  # resumed: nothing left to run, the same table
    again = capsys.readouterr()
    assert "nothing to run" in again.err and again.out == captured.out


def test_a_grid_key_given_twice_and_an_unknown_metric_are_refused_up_front(
        capsys: pytest.CaptureFixture[str]) -> None:
    path = str(SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T04.yaml")
    assert main(["sweep", path, "--grid", "period=0.1", "--grid", "period=0.2"]) == 2
    assert "period: given twice" in capsys.readouterr().err
    assert main(["sweep", path, "--grid", "period=0.1,0.2", "--metric", "nope"]) == 2
    assert "--metric: nope: not a figure of these runs (allowed: peak_error_x, rms_error_x, " \
        "peak_error_after_x, rms_error_after_x, final_error_x, control_peak_u, control_rms_u, " \
        "sim_time, wall_time, real_time_factor)\n" in capsys.readouterr().err
