"""Linear algebra per simulation of a batch, the same bits whatever the batch size."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def rows_times(M: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """M x per row: (a, b) or (…, a, b) times x (…, b) → (…, a).

    A stacked matmul (one small product per row, the same kernel whatever the number of
    rows), never one BLAS product over the whole batch: a 2-D ``x @ M.T`` goes through
    kernels whose rounding depends on the number of rows.
    """
    out: NDArray[np.float64] = np.matmul(M, x[..., None])[..., 0]
    return out
