"""What the machines' builders share: scenario sections turned into the shared parts
(reference models, the TDC laws, plug-in controllers), and errors of a component turned
into scenario errors."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from dtdc_twin import machines
from dtdc_twin.config import (
    ContinuousTDCConfig,
    ErrorFeedback,
    FirstOrderReferenceConfig,
    NaiveTDCConfig,
    ScenarioBase,
    SecondOrderReferenceConfig,
)
from dtdc_twin.controllers.base import ControlAffineModel, Controller, Matrix
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState, ModelEstimator
from dtdc_twin.controllers.error_design import acting_gain, input_range, place_error_poles
from dtdc_twin.controllers.per_row import PerRow, is_batched
from dtdc_twin.controllers.tdc import TimeDelayControl
from dtdc_twin.errors import ParameterError, ScenarioError
from dtdc_twin.plant import Plant, Vector
from dtdc_twin.plugin_config import PluginControllerConfig
from dtdc_twin.plugins import ControllerContext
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


def error_gain(config: ErrorFeedback, model: ControlAffineModel, reference: LinearReference,
               finite_difference: bool, channels: Sequence[str], source: str) -> Matrix:
    """The DT-TDC's K from a controller section: its `gain` (checked to lie in range(B)),
    or placed from `error_poles` / `error_bandwidth` (`controllers.error_design`) on the
    closed loop the controller has (velocities from differences when `finite_difference`).
    `channels` name the tracked quantities."""
    n, m = reference.n_states, reference.n_inputs
    basis = input_range(model, n)
    poles: list[list[float]]
    if config.error_bandwidth is not None:
        omega = per_channel(config.error_bandwidth, m, "controller.error_bandwidth", source)
        poles, key = [[float(np.exp(-w * reference.period))] * (n // m) for w in omega], (
            "controller.error_bandwidth")
    elif config.error_poles is not None:
        nested = [list(p) for p in config.error_poles if isinstance(p, tuple)]
        flat = [float(p) for p in config.error_poles if not isinstance(p, tuple)]
        poles = nested or [flat] * m
        key = "controller.error_poles"
    else:
        gain = np.asarray(config.gain, dtype=float)
        gain = gain * np.eye(n) if gain.ndim == 0 else gain
        if gain.shape != (n, n):
            raise ScenarioError(source, "controller.gain", f"must be a scalar or a {n}x{n} "
                                f"matrix, got shape {gain.shape}")
        with keyed([source], {"gain": "controller.gain"}):
            return acting_gain(gain, basis, _state_names(channels, n))
    with keyed([source], {"error_poles": key}):
        return place_error_poles(reference, basis, poles, finite_difference, channels)


def _state_names(channels: Sequence[str], n: int) -> list[str]:
    """Names of the n reference states: the channels, then their rates."""
    if n == len(channels):
        return list(channels)
    return [*channels, *(f"{c}_dot" for c in channels)] if n == 2 * len(channels) else [
        f"x{i + 1}" for i in range(n)]


def tdc(config: ErrorFeedback | ContinuousTDCConfig | NaiveTDCConfig,
        model: ControlAffineModel, reference: LinearReference, n_measured: int,
        period: float, channels: Sequence[str], source: str,
        estimator: ModelEstimator | None = None) -> Controller:
    """The shared TDC laws: DT-TDC (a `dt_tdc` section) on the full state (from finite
    differences when only positions are measured) with its designed or given K and, if
    given, the `estimator` adapting its model; the continuous TDC or its naive
    discretization. `channels` name the tracked quantities."""
    n = reference.n_states
    if isinstance(config, ErrorFeedback):
        finite_difference = n != n_measured
        gain = error_gain(config, model, reference, finite_difference, channels, source)
        inner = DiscreteTDC(model, reference, gain, estimator)
        return FiniteDifferenceState(inner) if finite_difference else inner
    delay = round(config.delay / period) if isinstance(config, ContinuousTDCConfig) else 1
    derivative: Literal["forward", "backward"] = (
        "forward" if isinstance(config, ContinuousTDCConfig) else "backward")
    return TimeDelayControl(model, reference, delay, derivative)


def plugin(config: PluginControllerConfig, plant: Plant, reference: LinearReference,
           machine: str, period: float, source: str) -> Controller:
    """A plug-in's controller, built by its factory from what a controller may know (the
    `ControllerContext`: names, units and ranges of the plant's channels, never the plant).

    A single-run controller (``batched = False``) is stepped per simulation by `PerRow`,
    each simulation with its own instance. A `ParameterError` of the factory is an error at
    ``controller.<its parameter>``; anything else it raises, or a controller whose period
    is not the scenario's, an error at ``controller``.
    """
    kind = config.kind
    context = ControllerContext(
        machine=machine, kind=kind, period=period, reference=reference,
        input_names=tuple(plant.input_names), sensor_names=tuple(plant.sensor_names),
        tracked_names=tuple(plant.tracked_names),
        units=MappingProxyType(machines.spec_of(machine).units.channels()),
        u_min=_frozen(plant.u_min), u_max=_frozen(plant.u_max),
        y_min=_frozen(plant.y_min), y_max=_frozen(plant.y_max), options=config.options)

    def make() -> Any:
        try:
            return config.plugin.factory(context)
        except ParameterError as exc:
            raise ScenarioError(source, f"controller.{exc.parameter}", exc.message) from None
        except Exception as exc:  # the plug-in's own failure: one line, not a traceback
            raise ScenarioError(source, "controller", f"plug-in {kind!r} could not build its "
                                f"controller: {type(exc).__name__}: {exc}") from None

    controller = make()
    missing = [a for a in ("period", "reset", "step") if not hasattr(controller, a)]
    if missing:
        raise ScenarioError(source, "controller", f"plug-in {kind!r} built a "
                            f"{type(controller).__name__}, which has no {', '.join(missing)} "
                            "(see dtdc_twin.controllers.base.Controller)")
    if not isinstance(controller.period, float | int) or \
            abs(controller.period - period) > 1e-12 * period:
        raise ScenarioError(source, "controller", f"plug-in {kind!r} built a controller of "
                            f"period {controller.period!r}, not the scenario's {period} s")
    return controller if is_batched(controller) else PerRow(controller, make)


def _frozen(values: Vector) -> Vector:
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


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
