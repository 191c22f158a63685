"""Reference models: sampled exactly or by Euler, as python-control's c2d would."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin.reference import LinearReference


@pytest.mark.parametrize("T", [0.01, 0.4])
def test_first_order_exact_is_exp(T: float) -> None:
    ref = LinearReference.first_order(2.0, T, "exact")
    assert ref.F[0, 0] == pytest.approx(np.exp(-T / 2.0), rel=1e-13)
    assert ref.G[0, 0] == pytest.approx(1.0 - np.exp(-T / 2.0), rel=1e-12)


def test_second_order_euler_is_eq_12() -> None:
    T, wn, zeta = 0.05, 2.0, 2.0
    ref = LinearReference.second_order([wn, wn], [zeta, zeta], T, "euler")
    np.testing.assert_allclose(ref.F, np.eye(4) + T * ref.A)
    np.testing.assert_allclose(ref.G, T * ref.B)
    np.testing.assert_allclose(ref.A[2:, :2], -wn**2 * np.eye(2))
    np.testing.assert_allclose(ref.A[2:, 2:], -2 * zeta * wn * np.eye(2))
    np.testing.assert_allclose(ref.B[2:], wn**2 * np.eye(2))


def test_exact_sampling_matches_the_continuous_step_response() -> None:
    """Critically damped: q(t) = 1 − (1 + ωt)e^{−ωt} for a unit step from rest."""
    wn, T = 3.0, 0.01
    ref = LinearReference.second_order(wn, 1.0, T, "exact")
    x = ref.simulate(np.ones((201, 1)), np.zeros(2))
    t = np.arange(201) * T
    np.testing.assert_allclose(x[:, 0], 1 - (1 + wn * t) * np.exp(-wn * t), atol=1e-12)
    assert ref.F.flags.writeable is False
