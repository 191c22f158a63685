"""The parameters of a calibration: the scenario keys given to ``--fit``, one scalar each."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from dtdc_twin.calibration.replay import KeySpec, Values
from dtdc_twin.errors import ScenarioError


@dataclass(frozen=True)
class FitParameter:
    """One scalar the fit may change.

    Attributes:
      label: ``key`` for a scalar key, ``key.component`` for a component of a vector key.
      key: the scenario key.
      index: the component's index in the key's vector, None for a scalar key.
      unit: the unit of the value.
      initial: the base scenario's value.
      low, high: the bounds the fit keeps it in.
      scale: the unit the optimizer measures it in (|initial|, or the key's floor).
    """

    label: str
    key: str
    index: int | None
    unit: str
    initial: float
    low: float
    high: float
    scale: float


def parse(items: Sequence[str], keys: Mapping[str, KeySpec],
          initial: Mapping[str, float | tuple[float, ...]], machine: str) -> list[FitParameter]:
    """The parameters named by ``--fit`` items (comma-separated keys; a vector key stands for
    all its components, ``key.component`` for one), with bounds and scales from `keys` and
    initial values from `initial`."""
    names = [name.strip() for item in items for name in item.split(",") if name.strip()]
    if not names:
        raise ScenarioError("--fit", "", f"no key to fit (allowed: {_allowed(keys)})")
    out: list[FitParameter] = []
    for name in names:
        spec, index = _find(name, keys)
        if spec is None:
            raise ScenarioError("--fit", name, f"not a key the {machine} twin can be fitted "
                                f"on (allowed: {_allowed(keys)})")
        indices = [index] if index is not None or spec.components is None else \
            list(range(len(spec.components)))
        for i in indices:
            value = initial[spec.key]
            x = float(value[i]) if isinstance(value, tuple) and i is not None else \
                float(value)  # type: ignore[arg-type]
            label = spec.key if i is None or spec.components is None else \
                f"{spec.key}.{spec.components[i]}"
            if any(p.label == label for p in out):
                raise ScenarioError("--fit", name, f"{label} is named twice")
            low, high = spec.bounds(x)
            low, high = min(low, x), max(high, x)
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ScenarioError("--fit", name, f"no room to fit {label} = {x:g}")
            out.append(FitParameter(label, spec.key, i if spec.components else None,
                                    spec.unit, x, low, high, max(abs(x), spec.scale_floor)))
    return out


def _find(name: str, keys: Mapping[str, KeySpec]) -> tuple[KeySpec | None, int | None]:
    if name in keys:
        return keys[name], None
    key, _, component = name.rpartition(".")
    spec = keys.get(key)
    if spec is not None and spec.components is not None and component in spec.components:
        return spec, spec.components.index(component)
    return None, None


def _allowed(keys: Mapping[str, KeySpec]) -> str:
    return ", ".join(s.key + (f"[.{'|'.join(s.components)}]" if s.components else "")
                     for s in keys.values())


def values(params: Sequence[FitParameter], x: Sequence[float],
           initial: Mapping[str, float | tuple[float, ...]]) -> dict[str, float | tuple[float,
                                                                                    ...]]:
    """The keys' values with parameter i at x[i] (SI): vector keys keep the components that
    are not fitted at their initial values."""
    out: dict[str, float | tuple[float, ...]] = {}
    for p, value in zip(params, x, strict=True):
        if p.index is None:
            out[p.key] = float(value)
        else:
            current = out.get(p.key, initial[p.key])
            assert isinstance(current, tuple)
            vector = list(current)
            vector[p.index] = float(value)
            out[p.key] = tuple(vector)
    return out


def overrides(fitted: Values) -> list[str]:
    """``key=value`` overrides (YAML values) of fitted key values."""
    out = []
    for key, value in fitted.items():
        v = list(value) if isinstance(value, tuple) else value
        out.append(f"{key}={json.dumps(v)}")  # JSON is YAML
    return out
