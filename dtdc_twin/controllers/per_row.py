"""A controller written for one run, stepped for a batch: one instance per simulation.

A single-run controller declares ``batched = False`` and steps 1-D arrays:
``reset()``, ``step(y (ny,), r (m,)) -> u (p,)``, ``diagnostics`` name → (k,). `PerRow`
gives it the batched protocol of `dtdc_twin.controllers.base.Controller`: row i of a batch
is stepped by instance i alone, so simulation i gives what it gives run alone.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from dtdc_twin.controllers.base import Vector
from dtdc_twin.errors import DtdcError


def is_batched(controller: Any) -> bool:
    """Whether a controller steps (n, k) arrays (the protocol) rather than one run's
    vectors: True unless it declares ``batched = False``."""
    return bool(getattr(controller, "batched", True))


class PerRow:
    """n instances of a single-run controller, one per row.

    Args:
      first: an instance (its ``period`` and ``channels`` are the adapter's).
      make: builds another instance (None: `first` serves batches of one only).
    """

    batched = True

    def __init__(self, first: Any, make: Callable[[], Any] | None = None) -> None:
        self.period: float = first.period
        self.channels: Mapping[str, tuple[str, ...]] = getattr(first, "channels", {})
        self.first = first
        self._make = make
        self._pool = [first]
        self._rows: list[Any] = []
        self._diagnostics: dict[str, Vector] = {}

    def reset(self, n: int) -> None:
        if n > 1 and self._make is None:
            raise DtdcError(f"{type(self._pool[0]).__name__} runs one simulation at a time "
                            f"(batched = False), got a batch of {n}: register it as a "
                            "plug-in so that each simulation gets its own instance")
        while len(self._pool) < n:
            assert self._make is not None
            self._pool.append(self._make())
        self._rows = self._pool[:n]
        for controller in self._rows:
            controller.reset()
        self._diagnostics = _stack([_diagnostics(c) for c in self._rows])

    def step(self, y: Vector, r: Vector) -> Vector:
        u = np.stack([np.asarray(c.step(y[i].copy(), r[i].copy()), dtype=float)
                      for i, c in enumerate(self._rows)])
        self._diagnostics = _stack([_diagnostics(c) for c in self._rows])
        return u

    @property
    def diagnostics(self) -> Mapping[str, Vector]:
        return self._diagnostics


def _diagnostics(controller: Any) -> Mapping[str, Any]:
    return getattr(controller, "diagnostics", None) or {}


def _stack(rows: list[Mapping[str, Any]]) -> dict[str, Vector]:
    """Each row's diagnostics (k,) stacked into (n, k); every row must have the same."""
    keys = list(rows[0]) if rows else []
    if any(list(r) != keys for r in rows):
        raise DtdcError("the diagnostics differ between instances: "
                        + "; ".join(f"row {i}: {', '.join(r)}" for i, r in enumerate(rows)))
    return {k: np.stack([np.asarray(r[k], dtype=float).reshape(-1) for r in rows])
            for k in keys}
