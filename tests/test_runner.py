"""The runner: deterministic, stops cleanly on divergence, sensors as the scenario says."""

from __future__ import annotations

import numpy as np

from tests.helpers import FIRST_ORDER, run_file

NOISY = ("sensors.noise_std=0.002", "sensors.quantization=0.001", "seed=7")


def test_same_scenario_and_seed_give_bit_identical_runs() -> None:
    path = FIRST_ORDER / "fig2_dt_tdc_T004.yaml"
    _, a = run_file(path, *NOISY)
    _, b = run_file(path, *NOISY)
    assert a.series.keys() == b.series.keys()
    for name in a.series:
        np.testing.assert_array_equal(a[name], b[name])
    _, c = run_file(path, *NOISY[:2], "seed=8")
    assert not np.array_equal(a["measured"], c["measured"])


def test_noise_and_quantization_reach_only_the_measurement() -> None:
    _, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T004.yaml", *NOISY)
    measured, tracked = tr["measured"][:, 0], tr["tracked"][:, 0]
    np.testing.assert_allclose(measured / 0.001, np.round(measured / 0.001), atol=1e-9)
    assert 0.001 < np.std(measured - tracked) < 0.004
    assert tr.status == "converged"


def test_a_diverging_run_stops_and_keeps_what_it_logged() -> None:
    sc, tr = run_file(FIRST_ORDER / "fig1_naive_tdc.yaml")
    assert tr.status == "diverged" and tr.diverged_at is not None
    assert tr.status_text == f"diverged at t = {tr.diverged_at:.3f} s"
    assert tr.t[-1] == tr.diverged_at < sc.duration
    assert abs(tr["error"][-1, 0]) > sc.metrics.max_abs_error
    assert all(len(s.values) == len(tr.t) for s in tr.series.values())
    assert np.all(np.isfinite(tr["tracked"]))


def test_the_controller_sees_the_filtered_sensor_not_the_state() -> None:
    _, tr = run_file(FIRST_ORDER / "fig2_dt_tdc_T004.yaml",
                     "sensors.lowpass_time_constant=0.02")
    lag = tr["tracked"][1:20, 0] - tr["measured"][1:20, 0]
    assert np.all(lag > 0)
