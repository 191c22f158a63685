"""Bit-identity of batched controllers: row i of a batch equals that simulation run alone."""

from __future__ import annotations

import numpy as np

from dtdc_twin.controllers.base import Controller


def run_batch(controller: Controller, y: np.ndarray, r: np.ndarray
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Steps `controller` from `reset(n)` through y (N, n, ny), r (N, n, m).

    Returns u (N, n, p) and each diagnostic (N, n, k).
    """
    controller.reset(y.shape[1])
    first = {name: value.copy() for name, value in controller.diagnostics.items()}
    us, diags = [], {name: [value] for name, value in first.items()}
    for yk, rk in zip(y, r, strict=True):
        us.append(controller.step(yk, rk))
        assert controller.diagnostics.keys() == diags.keys()
        for name, value in controller.diagnostics.items():
            diags[name].append(value.copy())
    return np.array(us), {name: np.array(v) for name, v in diags.items()}


def assert_rows_independent(controller: Controller, y: np.ndarray, r: np.ndarray
                            ) -> np.ndarray:
    """Row i of the batch run through y (N, n, ny), r (N, n, m) equals, exactly (NaN where
    NaN), row i run alone as a batch of one (the same controller, reset), for u and every
    diagnostic.

    Returns the batch's u (N, n, p).
    """
    n = y.shape[1]
    assert n >= 5 and y.shape[0] >= 20
    with np.errstate(all="ignore"):  # the NaN/inf rows' own warnings
        return _compare_rows(controller, y, r)


def _compare_rows(controller: Controller, y: np.ndarray, r: np.ndarray) -> np.ndarray:
    n = y.shape[1]
    u, diags = run_batch(controller, y, r)
    assert u.shape[:2] == (y.shape[0], n) and u.dtype == np.float64
    for name, value in diags.items():
        assert value.shape[:2] == (y.shape[0] + 1, n), name
    for i in range(n):
        u_i, diags_i = run_batch(controller, y[:, i:i + 1], r[:, i:i + 1])
        assert np.array_equal(u[:, i:i + 1], u_i, equal_nan=True), f"row {i}: u"
        for name, value in diags.items():
            assert np.array_equal(value[:, i:i + 1], diags_i[name], equal_nan=True), (
                f"row {i}: {name}")
    return u
