"""The designed error feedback on the MuJoCo heavy arm against the paper's K = 0, the start
and the sensor noise (the README's control-design tables, with margins)."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate_batch, spec_of
from dtdc_twin.design_report import after
from dtdc_twin.metrics import summarize
from dtdc_twin.paths import SCENARIOS_DIR

TWO_LINK = SCENARIOS_DIR / "two_link"
PAPER, DESIGNED = TWO_LINK / "fig3_dt_tdc_0kg.yaml", TWO_LINK / "designed_dt_tdc_0kg.yaml"
PAYLOADS = (0, 300, 1000)
HOLD = "start={hold: 8.0}"


def errors_after(path: object, *overrides: str, payloads: tuple[int, ...] = PAYLOADS
                 ) -> np.ndarray:
    """Peak |q − q_d| after the transient [rad] per payload; every run converges."""
    scs = [scenario.load(path, [f"plant.payload_mass={m}", *overrides])  # type: ignore[arg-type]
           for m in payloads]
    out = []
    for sc, tr in zip(scs, simulate_batch(scs), strict=True):
        summary = summarize(tr, sc.metrics, spec_of(sc))
        assert summary.status == "converged", (sc.plant.payload_mass, overrides)
        out.append(after(summary.values))
    return np.array(out)


@pytest.fixture(scope="module")
def paper() -> np.ndarray:
    return errors_after(PAPER)


@pytest.fixture(scope="module")
def designed() -> np.ndarray:
    return errors_after(DESIGNED)


def test_designed_k_cuts_the_error_after_the_transient_at_every_payload(
        paper: np.ndarray, designed: np.ndarray) -> None:
    """At 300 kg more than 6× below K = 0 (measured 9.5×), and below it at 0 and 1000 kg."""
    assert designed[1] < paper[1] / 6
    assert np.all(designed < paper / 2)


def test_designed_k_payload_ratio(paper: np.ndarray, designed: np.ndarray) -> None:
    """300 kg / 0 kg: 5.2 with K = 0, 2.9 with the design; the 1.5 of a payload-blind loop
    it does not reach (the one-sample-old δ̂'s lag grows with the payload's δ changes); the
    payload estimate does (`test_two_link_payload_estimate.py`)."""
    assert designed[1] / designed[0] < 4.0 < paper[1] / paper[0]


def test_a_held_start_removes_the_payload_sag_from_k0_but_not_the_0_kg_error(
        paper: np.ndarray) -> None:
    held = errors_after(PAPER, HOLD, payloads=(0, 300))
    assert held[0] == pytest.approx(paper[0], rel=1e-6)  # at 0 kg the model's gravity is exact
    assert held[1] < 0.7 * paper[1]


def test_the_gain_stops_paying_under_heavy_sensor_noise() -> None:
    """σ = 1 mrad at 0 kg: ω = 9 rad/s is worse than K = 0 and than ω = 3 rad/s; at
    σ = 0.1 mrad the 7 rad/s design still keeps 300 kg more than 5× below K = 0."""
    heavy = "sensors.noise_std=1e-3"
    k0 = errors_after(PAPER, heavy, payloads=(0,))[0]
    slow = errors_after(DESIGNED, heavy, "controller.error_bandwidth=3", payloads=(0,))[0]
    scs = [scenario.load(DESIGNED, [heavy, "controller.error_bandwidth=9"])]
    fast = after(summarize(simulate_batch(scs)[0], scs[0].metrics, spec_of(scs[0])).values)
    assert fast > 1.5 * k0 and fast > 2 * slow
    light = "sensors.noise_std=1e-4"
    assert errors_after(DESIGNED, light, payloads=(300,))[0] < errors_after(
        PAPER, light, payloads=(300,))[0] / 5
