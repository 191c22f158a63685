"""What the machines' builders share: scenario sections turned into the shared parts
(reference models, the TDC laws), and errors of a component turned into scenario errors."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from typing import Literal

import numpy as np

from dtdc_twin.config import (
    ContinuousTDCConfig,
    DiscreteTDCConfig,
    FirstOrderReferenceConfig,
    NaiveTDCConfig,
    ScenarioBase,
    SecondOrderReferenceConfig,
)
from dtdc_twin.controllers.base import ControlAffineModel, Controller
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.controllers.tdc import TimeDelayControl
from dtdc_twin.errors import ParameterError, ScenarioError
from dtdc_twin.reference import LinearReference


def per_channel(value: float | tuple[float, ...], n: int, key: str,
                source: str) -> np.ndarray:
    """A scalar or per-channel scenario value as (n,); `key` and `source` name it in errors."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size not in (1, n):
        raise ScenarioError(source, key, f"needs 1 or {n} values, got {values.size}")
    return np.broadcast_to(values, (n,)).copy()


def reference(scenario: ScenarioBase, n_channels: int, source: str) -> LinearReference:
    """The scenario's desired dynamics at its period, one channel per tracked quantity."""
    config = scenario.reference
    if isinstance(config, FirstOrderReferenceConfig):
        tau = per_channel(config.time_constant, n_channels, "reference.time_constant", source)
        return LinearReference.first_order(tau, scenario.period, config.discretization)
    assert isinstance(config, SecondOrderReferenceConfig)
    wn = per_channel(config.natural_frequency, n_channels, "reference.natural_frequency",
                     source)
    zeta = per_channel(config.damping, n_channels, "reference.damping", source)
    return LinearReference.second_order(wn, zeta, scenario.period, config.discretization)


def tdc(config: DiscreteTDCConfig | ContinuousTDCConfig | NaiveTDCConfig,
        model: ControlAffineModel, reference: LinearReference, n_measured: int,
        period: float, source: str) -> Controller:
    """The shared TDC laws: DT-TDC on the full state (from finite differences when only
    positions are measured), the continuous TDC or its naive discretization."""
    n = reference.n_states
    if isinstance(config, DiscreteTDCConfig):
        gain = np.asarray(config.gain, dtype=float)
        gain = gain * np.eye(n) if gain.ndim == 0 else gain
        if gain.shape != (n, n):
            raise ScenarioError(source, "controller.gain",
                                f"must be a scalar or a {n}x{n} matrix, got shape {gain.shape}")
        inner = DiscreteTDC(model, reference, gain)
        return inner if n == n_measured else FiniteDifferenceState(inner)
    delay = round(config.delay / period) if isinstance(config, ContinuousTDCConfig) else 1
    derivative: Literal["forward", "backward"] = (
        "forward" if isinstance(config, ContinuousTDCConfig) else "backward")
    return TimeDelayControl(model, reference, delay, derivative)


@contextlib.contextmanager
def keyed(sources: Sequence[str], keys: Mapping[str, str]) -> Iterator[None]:
    """Turn a component's `ParameterError` into a `ScenarioError` at the scenario key that
    `keys` maps its parameter to (its own name if unmapped), in the source of the
    simulation it is about (the first's for a shared parameter)."""
    try:
        yield
    except ParameterError as exc:
        source = sources[exc.simulation or 0]
        raise ScenarioError(source, keys.get(exc.parameter, exc.parameter),
                            exc.message) from None
