"""The payload estimated into the arm's design model (beyond the paper): its terms against
the point-mass model, its convergence against the gradient law, and what it buys on the
MuJoCo arm (the README's control-design table, with margins)."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate_batch
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.two_link.payload_estimate import PayloadEstimate
from dtdc_twin.machines.two_link.point_mass import STICK_LENGTH, PointMassArm
from dtdc_twin.paths import SCENARIOS_DIR
from tests.test_two_link_error_design import errors_after

TWO_LINK = SCENARIOS_DIR / "two_link"
ESTIMATED = TWO_LINK / "estimated_payload_dt_tdc_0kg.yaml"
ARM = PointMassArm.from_published()
RNG = np.random.default_rng(7)
POSES = np.column_stack([RNG.uniform(-0.5, 1.2, 20), RNG.uniform(-2.5, -0.2, 20)])


def tip(q: np.ndarray) -> np.ndarray:
    """The payload site in the arm plane (x, z) [m], (n, 2), for joint angles q, (n, 2)."""
    return ARM.l1 * np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0])]) + STICK_LENGTH * (
        np.column_stack([np.cos(q[:, 0] + q[:, 1]), np.sin(q[:, 0] + q[:, 1])]))


def test_payload_terms_are_1_kg_at_the_stick_tip() -> None:
    """D_p = JᵀJ and G_p = g ∂z/∂q with J = ∂p/∂q of the tip, by central differences;
    and G₀ + m G_p is the gravity of the point-mass arm with m lumped into link 2."""
    estimate = PayloadEstimate(ARM, 0.05, 0.5)
    D_p, G_p = estimate.terms(POSES)
    h = 1e-6
    J = np.stack([(tip(POSES + h * e) - tip(POSES - h * e)) / (2 * h) for e in np.eye(2)],
                 axis=2)  # (n, 2 coordinates, 2 joints)
    np.testing.assert_allclose(D_p, np.einsum("nki,nkj->nij", J, J), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(G_p, ARM.g * J[:, 1, :], rtol=1e-8, atol=1e-8)
    m = 300.0
    estimate.reset(len(POSES))
    estimate.mass[:] = m
    D, G = estimate.inertia_and_gravity(POSES)
    m2 = ARM.m2 + m
    lumped = PointMassArm(m1=ARM.m1, m2=m2, c1=ARM.c1, l1=ARM.l1,
                          c2=((ARM.m2 * ARM.c2[0] + m * STICK_LENGTH) / m2,
                              ARM.m2 * ARM.c2[1] / m2))
    np.testing.assert_allclose(G, lumped.gravity(POSES), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(D, ARM.mass_matrix(POSES) + m * D_p, rtol=1e-12)


def test_held_still_the_estimate_converges_geometrically_with_its_time_constant() -> None:
    """At rest under a true payload m the model misses r = (m̂ − m) G_p, so each step
    takes m̂ − m by the factor (1 − T/τ): m̂(k) = m (1 − (1 − T/τ)^k) from m̂ = 0."""
    T, tau, m = 0.05, 0.5, np.array([100.0, 300.0, 1000.0])
    estimate = PayloadEstimate(ARM, T, tau)
    estimate.reset(3)
    x = np.zeros((3, 4))
    x[:, :2] = POSES[:3]
    _, G_p = estimate.terms(x[:, :2])
    for k in range(1, 41):
        D, _ = estimate.inertia_and_gravity(x[:, :2])
        delta = np.zeros((3, 4))
        delta[:, 2:] = np.linalg.solve(D, ((estimate.mass - m)[:, None] * G_p)[..., None])[..., 0]
        estimate.update(x, delta)
        np.testing.assert_allclose(estimate.mass, m * (1 - (1 - T / tau) ** k), rtol=1e-9)


@pytest.fixture(scope="module")
def estimated() -> np.ndarray:
    return errors_after(ESTIMATED)


def test_the_estimate_makes_the_error_after_the_transient_payload_blind(
        estimated: np.ndarray) -> None:
    """300 kg / 0 kg ≤ 1.5 (measured 1.01) and 1000 kg / 0 kg too (1.08); with the designed
    K alone 2.9 and 21."""
    ratios = estimated / estimated[0]
    assert ratios[1] <= 1.5 and ratios[2] <= 1.5


def test_the_estimate_cuts_the_error_below_k0_and_the_designed_k(estimated: np.ndarray) -> None:
    """At 300 kg more than 5× below K = 0 (measured 33×) and below the designed K alone."""
    paper = errors_after(TWO_LINK / "fig3_dt_tdc_0kg.yaml", payloads=(300,))
    designed = errors_after(TWO_LINK / "designed_dt_tdc_0kg.yaml", payloads=(300,))
    assert estimated[1] < paper[0] / 5 and estimated[1] < designed[0] / 2


def test_the_estimate_finds_the_payload_and_follows_a_pick_up() -> None:
    """m̂ at the end of the steps: the payload plus what the point-mass model's gravity
    misses at that pose along G_p (45 kg, the same at every payload); after a 300 kg pick-up
    at 6 s the same."""
    overrides = ["controller.error_bandwidth=7", "controller.payload_estimate={time_constant: 0.5}"]
    scs = [scenario.load(TWO_LINK / "pickup_300kg_dt_tdc.yaml", [*overrides, *v])
           for v in (["plant.payload_changes=[]"],
                     ["plant.payload_changes=[]", "plant.payload_mass=1000"], [])]
    final = np.array([tr["controller/payload_estimate"][-1, 0] for tr in simulate_batch(scs)])
    bias = final - [0.0, 1000.0, 300.0]
    assert np.all((bias > 20.0) & (bias < 70.0)) and np.ptp(bias) < 2.0


def test_without_the_option_the_model_is_the_papers_and_a_bad_time_constant_is_refused() -> None:
    plain = assemble(scenario.load(TWO_LINK / "designed_dt_tdc_0kg.yaml"), "x").controller
    assert isinstance(plain, FiniteDifferenceState) and isinstance(plain.inner, DiscreteTDC)
    assert plain.inner.estimator is None
    with pytest.raises(ScenarioError, match=r"controller\.payload_estimate\.time_constant: "
                       r"must exceed the period 0\.05 s, got 0\.05 s$"):
        assemble(scenario.load(ESTIMATED, ["controller.payload_estimate.time_constant=0.05"]),
                 str(ESTIMATED))
