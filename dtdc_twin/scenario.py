"""Scenario files: read, override and validate into a machine's frozen scenario type.

A scenario is a YAML mapping (see `scenarios/` and the README for the keys). Its
``plant.kind`` names the machine (`dtdc_twin.machines`), whose scenario type validates the
rest. `load()` reads a file, applies ``key.path=value`` overrides, validates it and returns
the frozen scenario; any problem raises `ScenarioError` naming the file (or the override),
the key path and what is allowed.
"""

from __future__ import annotations

import copy
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from dtdc_twin import machines
from dtdc_twin.config import ScenarioBase, UniformUncertainty, origin
from dtdc_twin.config_errors import default_value, describe, names, related_keys
from dtdc_twin.errors import ScenarioError
from dtdc_twin.inputs import load_yaml, quote, read_text
from dtdc_twin.units import UnitError

#: Any machine's scenario (each machine's type subclasses it).
Scenario = ScenarioBase


def load(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario file.

    Args:
      path: the YAML file (a regular UTF-8 file of at most `inputs.MAX_FILE_BYTES`).
      overrides: ``key.path=value`` strings; value is parsed as YAML (``period=0.02``,
        ``controller.kind=naive_tdc``, ``plant.payload_mass=300``); ``key[i]`` addresses
        element i of a list (``plant.hydraulics.dead_zone[0]=0.1``).
    """
    return parse(read_text(path), str(path), overrides)


def parse(text: str, source: str, overrides: Sequence[str] = ()) -> Scenario:
    """Validate scenario YAML `text`; `source` names it in error messages."""
    raw = load_yaml(text, source)
    if not isinstance(raw, dict):
        raise ScenarioError(source, "", "must be a YAML mapping of scenario keys "
                            f"(allowed: {names(ScenarioBase.model_fields)})")
    overridden = {}
    for item in overrides:
        key, _ = apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def validate(raw: Mapping[str, Any], source: str,
             overridden: Mapping[str, str] | None = None) -> Scenario:
    """Validate a raw mapping as the scenario type of its machine (``plant.kind``); errors
    at an overridden key name the override as the source. Each declared uncertainty's key
    must take its values (checked with its lower bound or mean)."""
    overridden = dict(overridden or {})
    cls = _scenario_type(raw, source, overridden)
    try:
        scenario = cls.model_validate(raw)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # a wrong unit says more than the other alternatives of a union that failed with it
        error = next((e for e in errors if isinstance((e.get("ctx") or {}).get("error"),
                                                      UnitError)), errors[0])
        key, message = describe(error, raw, cls)
        where = next((o for k in (key, *related_keys(error))
                      if (o := origin(overridden, k, source)) != source), source)
        raise ScenarioError(where, key, message) from None
    scenario._overrides = overridden
    _check_uncertain_keys(scenario, raw, source, overridden)
    return scenario


def _check_uncertain_keys(scenario: Scenario, raw: Mapping[str, Any], source: str,
                          overridden: Mapping[str, str]) -> None:
    """Every declared uncertainty names a key that takes a number (its lower bound, or its
    mean, stands for the draws)."""
    for i, u in enumerate(scenario.uncertainty):
        value = u.low if isinstance(u, UniformUncertainty) else u.mean
        probe = copy.deepcopy(dict(raw))
        probe.pop("uncertainty", None)
        where = origin(dict(overridden), f"uncertainty.{i}.key", source)
        try:
            apply_override(probe, f"{u.key}={value!r}")
            validate(probe, source)
        except ScenarioError as exc:
            raise ScenarioError(where, f"uncertainty.{i}.key", f"{u.key!r} cannot be drawn: "
                                f"{exc.key + ': ' if exc.key else ''}{exc.message}") from None


def _scenario_type(raw: Mapping[str, Any], source: str,
                   overridden: dict[str, str]) -> type[ScenarioBase]:
    """The scenario type of the machine that ``plant.kind`` names."""
    plant = raw.get("plant")
    kind = plant.get("kind") if isinstance(plant, dict) else None
    if plant is None:
        raise ScenarioError(origin(overridden, "plant", source), "plant",
                            "required key is missing")
    if not isinstance(plant, dict) or kind is None:
        raise ScenarioError(origin(overridden, "plant", source), "plant",
                            "needs a 'kind' key naming the machine (allowed: "
                            f"{', '.join(machines.kinds())})")
    spec = machines.find(kind) if isinstance(kind, str) else None
    if spec is None:
        raise ScenarioError(origin(overridden, "plant.kind", source), "plant.kind",
                            f"unknown kind {quote(kind)} (allowed: "
                            f"{', '.join(machines.kinds())})")
    return spec.scenario


def dump(scenario: Scenario) -> str:
    """The scenario as YAML, every default filled in (what a run actually used)."""
    return yaml.safe_dump(scenario.model_dump(mode="json", by_alias=True), sort_keys=False)


def with_overrides(scenario: Scenario, overrides: Sequence[str], source: str) -> Scenario:
    """A copy of `scenario` with ``key.path=value`` overrides applied and re-validated."""
    raw = scenario.model_dump(mode="json", by_alias=True, exclude_unset=True)
    overridden = {}
    for item in overrides:
        key, _ = apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def parse_key(key: str, source: str) -> list[str | int]:
    """``a.b[0].c`` → ``["a", "b", 0, "c"]``; `source` names it in errors."""
    path: list[str | int] = []
    for part in key.split("."):
        match = _PART.fullmatch(part)
        if match is None:
            raise ScenarioError(source, key, "expected a key path like plant.payload_mass or "
                                "plant.hydraulics.dead_zone[0] (names, dots, [index])")
        path.append(match["name"])
        path += [int(i) for i in _INDEX.findall(match["indices"])]
    return path


def dotted(path: Sequence[str | int]) -> str:
    """The key path as the errors spell it: ``plant.hydraulics.dead_zone.0``."""
    return ".".join(map(str, path))


def apply_override(raw: dict[str, Any], item: str) -> tuple[str, Any]:
    """Set ``key.path=value`` in `raw`; returns the key (dotted, indices as parts) and the
    value. A list element ``key[i]`` of a list the file does not give starts from the
    scenario type's default list."""
    source = f"--set {item}"
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(source, "", "expected key.path=value")
    value = load_yaml(text, source)
    path = parse_key(key, source)
    node: Any = raw
    for depth, part in enumerate(path[:-1]):
        here = path[: depth + 1]
        child = _child(node, part, source, here)
        if child is None:
            child = {} if isinstance(path[depth + 1], str) else _default_list(raw, here)
            if child is None:
                raise ScenarioError(source, dotted(here), "is not set, so it has no element "
                                    f"[{path[depth + 1]}]: give the whole list")
            node[part] = child
        node = child
    _set(node, path[-1], value, source, path)
    return dotted(path), value


def _child(node: Any, part: str | int, source: str, here: Sequence[str | int]) -> Any:
    """The value at `part` of a mapping or list on the way down a key path."""
    if isinstance(part, int):
        if not isinstance(node, list):
            raise ScenarioError(source, dotted(here[:-1]), f"is not a list, it has no "
                                f"element [{part}]")
        if part >= len(node):
            raise ScenarioError(source, dotted(here), f"index out of range (allowed: 0 … "
                                f"{len(node) - 1})")
        return node[part]
    if not isinstance(node, dict):
        raise ScenarioError(source, dotted(here[:-1]), "is not a mapping, cannot set a key "
                            "inside it")
    return node.get(part)


def _set(node: Any, part: str | int, value: Any, source: str,
         path: Sequence[str | int]) -> None:
    """Set `part` of a mapping or list (an existing element of a list) to `value`."""
    _child(node, part, source, path)  # the same checks as on the way down
    node[part] = value


def _default_list(raw: Mapping[str, Any], path: Sequence[str | int]) -> list[Any] | None:
    """The scenario type's default list at `path` (a fresh copy), or None: what a list the
    file leaves out stands for, so that one of its elements can be set."""
    plant = raw.get("plant")
    kind = plant.get("kind") if isinstance(plant, dict) else None
    spec = machines.find(kind) if isinstance(kind, str) else None
    value = default_value(spec.scenario, raw, path) if spec is not None else None
    return list(json.loads(json.dumps(value))) if isinstance(value, list | tuple) else None


_PART = re.compile(r"(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?P<indices>(\[[0-9]+\])*)")
_INDEX = re.compile(r"\[([0-9]+)\]")
