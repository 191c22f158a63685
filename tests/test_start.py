"""How a run starts: released at t = 0 (the default) or held at rest by its controller for a
settling time first (``start: {hold: SECONDS}``)."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate, simulate_batch, spec_of
from dtdc_twin.design_report import after
from dtdc_twin.errors import ScenarioError
from dtdc_twin.metrics import summarize
from dtdc_twin.paths import SCENARIOS_DIR
from tests.test_batch import assert_same_run

FIG2 = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
ARM = SCENARIOS_DIR / "two_link" / "fig5_dt_tdc_300kg.yaml"
HOLD = "start={hold: 2.0}"


def test_default_is_released() -> None:
    assert scenario.load(ARM).start == "released"
    assert scenario.load(ARM, [HOLD]).hold_samples == 40


@pytest.mark.parametrize(("override", "message"), [
    ("start={hold: 0.123}", r"^--set start=\{hold: 0\.123\}: start\.hold: 0\.123 s is not a "
     r"whole number of periods \(0\.05 s\)$"),
    ("start={hold: -1.0}", r"start\.hold: must be greater than 0"),
    ("start={hold: 1.0, x: 2}", r"start\.x: unknown key in start \(allowed: hold\)"),
    ("start=held", r"^--set start=held: start: must be .released. or \{hold: SECONDS\}"),
])
def test_bad_starts_are_one_line_errors(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as info:
        scenario.load(ARM, [override])
    assert "\n" not in str(info.value)


def test_a_hold_settles_the_estimate_before_the_reference_starts() -> None:
    """Released, δ̂(0) = δ(−1) = 0 (assumed) while the unknown 300 kg is there from the
    start; held for 2 s, δ̂(0) is within 2 % of the true lumped unknown δ₂ and the
    error after the transient is lower (the K = 0 design lets the start-up decay only at
    the reference's slow pole)."""
    released_sc, held_sc = scenario.load(ARM), scenario.load(ARM, [HOLD])
    released, held = simulate_batch([released_sc, held_sc])
    truth = held["truth/disturbance"][0]
    np.testing.assert_array_equal(released["controller/delta_hat"][0], 0.0)
    np.testing.assert_allclose(held["controller/delta_hat"][0, 2:], truth,
                               atol=0.02 * np.abs(truth).max())
    assert np.all(held.t >= 0.0) and held.t[0] == 0.0 and len(held.t) == len(released.t)
    assert np.abs(held["error"][0]).max() > 0.0  # the sag during the hold is kept
    after_released = after(summarize(released, released_sc.metrics, spec_of(released_sc)).values)
    after_held = after(summarize(held, held_sc.metrics, spec_of(held_sc)).values)
    assert after_held < 0.85 * after_released


def test_a_hold_keeps_the_scenario_times_of_events_and_signals() -> None:
    """The first-order disturbance steps at t = 0.5 s and the arm's payload is picked up at
    t = 1 s, held or not."""
    tr = simulate(scenario.load(FIG2, ["start={hold: 1.0}"]))
    d = tr["truth/disturbance"][:, 0]
    assert np.all(d[tr.t < 0.5 - 1e-9] == 0.0) and np.all(d[tr.t >= 0.5 - 1e-9] == 0.5)
    arm = simulate(scenario.load(ARM, [HOLD, "plant.payload_mass=0",
                                       "plant.payload_changes=[{time: 1.0, mass: 300}]"]))
    mass = arm["truth/payload"][:, 2]
    assert np.all(mass[arm.t < 1.0 - 1e-9] == 0.0) and np.all(mass[arm.t >= 1.0] == 300.0)


def test_held_runs_in_a_batch_are_the_runs_alone() -> None:
    variants = [scenario.load(ARM, [HOLD, *o]) for o in (
        [], ["plant.payload_mass=0"], ["plant.payload_mass=1000", "sensors.noise_std=1e-4",
                                       "seed=3"])]
    batch = simulate_batch(variants)
    for sc, tr in zip(variants, batch, strict=True):
        assert_same_run(tr, simulate(sc))


def test_an_environment_episode_starts_after_the_hold() -> None:
    """The dm_env episode begins at t = 0, after the scenario's controller held the arm."""
    from dtdc_twin.environment import make_environment
    sc = scenario.load(ARM, [HOLD])
    first = make_environment(sc).reset().observation["measured"]
    np.testing.assert_array_equal(first, simulate(sc)["measured"][0])
    assert not np.array_equal(first, simulate(scenario.load(ARM))["measured"][0])
