"""The paper's first-order claims (§1–§2, Figs. 1–2), on the shipped scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import FIRST_ORDER, run_file


def test_continuous_tdc_converges_and_rejects_the_disturbance() -> None:
    sc, tr = run_file(FIRST_ORDER / "fig1_continuous_tdc.yaml")
    assert tr.status == "converged"
    t, e = tr.t, np.abs(tr["error"][:, 0])
    assert e[t >= 2.0].max() < 0.01  # 1.5 s after the 0.5 step
    assert e[t >= sc.duration - 1.0].max() < 1e-3


def test_naive_discretization_diverges_in_a_growing_oscillation() -> None:
    _, tr = run_file(FIRST_ORDER / "fig1_naive_tdc.yaml")
    assert tr.status == "diverged"
    assert tr.diverged_at is not None and tr.diverged_at > 1.0
    e = tr["error"][:, 0]
    sign_changes = np.count_nonzero(np.diff(np.sign(e[e != 0])))
    assert sign_changes > 10  # it oscillates …
    first, last = np.abs(e[: len(e) // 3]).max(), np.abs(e[-len(e) // 3:]).max()
    assert last > 2 * first  # … with a growing amplitude


@pytest.mark.parametrize(("name", "bound", "after"), [
    ("fig2_dt_tdc_T004", 0.01, 2.0),
    ("fig2_dt_tdc_T04", 0.05, 3.0),
])
def test_dt_tdc_converges_at_small_and_large_periods(name: str, bound: float,
                                                     after: float) -> None:
    _, tr = run_file(FIRST_ORDER / f"{name}.yaml")
    assert tr.status == "converged"
    t, e = tr.t, np.abs(tr["error"][:, 0])
    assert e[t >= after].max() < bound


@pytest.mark.parametrize(("name", "after", "bound"), [
    ("fig2_dt_tdc_T004", 4.0, 1e-3),
    ("fig2_dt_tdc_T04", 6.0, 5e-3),
])
def test_dt_tdc_rejects_the_step_disturbance(name: str, after: float, bound: float) -> None:
    """Runs with and without d(t) meet again: the 0.5 step leaves no offset; its one-sample
    kick decays with the reference dynamics (τ = 1 s)."""
    path = FIRST_ORDER / f"{name}.yaml"
    _, with_d = run_file(path)
    _, without = run_file(path, "plant.disturbance=null")
    gap = np.abs(with_d["tracked"][:, 0] - without["tracked"][:, 0])
    assert gap[with_d.t >= after].max() < bound
    assert gap.max() > 0.01  # the disturbance did act


def test_dt_tdc_is_stable_where_the_naive_law_is_not() -> None:
    """At the same T = 0.05 s the discrete design converges, the naive one diverges."""
    _, dt = run_file(FIRST_ORDER / "fig2_dt_tdc_T004.yaml", "period=0.05")
    _, naive = run_file(FIRST_ORDER / "fig2_dt_tdc_T004.yaml", "period=0.05",
                        "controller.kind=naive_tdc", "metrics.max_abs_error=1.0",
                        "duration=15")
    assert dt.status == "converged"
    assert naive.status == "diverged"
