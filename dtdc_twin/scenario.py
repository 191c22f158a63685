"""Scenario files: read, override and validate into a machine's frozen scenario type.

A scenario is a YAML mapping (see `scenarios/` and the README for the keys). Its
``plant.kind`` names the machine (`dtdc_twin.machines`), whose scenario type validates the
rest. `load()` reads a file, applies ``key.path=value`` overrides, validates it and returns
the frozen scenario; any problem raises `ScenarioError` naming the file (or the override),
the key path and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from dtdc_twin import machines
from dtdc_twin.config import ScenarioBase, origin
from dtdc_twin.config_errors import describe, names
from dtdc_twin.errors import ScenarioError
from dtdc_twin.units import UnitError

#: Any machine's scenario (each machine's type subclasses it).
Scenario = ScenarioBase


def load(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario file.

    Args:
      path: the YAML file.
      overrides: ``key.path=value`` strings; value is parsed as YAML (``period=0.02``,
        ``controller.kind=naive_tdc``, ``plant.payload_mass=300``).
    """
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read file ({exc.strerror})") from None
    return parse(text, source, overrides)


def parse(text: str, source: str, overrides: Sequence[str] = ()) -> Scenario:
    """Validate scenario YAML `text`; `source` names it in error messages."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(source, "", f"not valid YAML{where}: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(source, "", "must be a YAML mapping of scenario keys "
                            f"(allowed: {names(ScenarioBase.model_fields)})")
    overridden = {}
    for item in overrides:
        key, _ = _apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def validate(raw: Mapping[str, Any], source: str,
             overridden: Mapping[str, str] | None = None) -> Scenario:
    """Validate a raw mapping as the scenario type of its machine (``plant.kind``); errors
    at an overridden key name the override as the source."""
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
        raise ScenarioError(origin(overridden, key, source), key, message) from None
    scenario._overrides = overridden
    return scenario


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
    spec = machines.find(kind)
    if spec is None:
        raise ScenarioError(origin(overridden, "plant.kind", source), "plant.kind",
                            f"unknown kind {kind!r} (allowed: {', '.join(machines.kinds())})")
    return spec.scenario


def dump(scenario: Scenario) -> str:
    """The scenario as YAML, every default filled in (what a run actually used)."""
    return yaml.safe_dump(scenario.model_dump(mode="json", by_alias=True), sort_keys=False)


def with_overrides(scenario: Scenario, overrides: Sequence[str], source: str) -> Scenario:
    """A copy of `scenario` with ``key.path=value`` overrides applied and re-validated."""
    raw = scenario.model_dump(mode="json", by_alias=True, exclude_unset=True)
    overridden = {}
    for item in overrides:
        key, _ = _apply_override(raw, item)
        overridden[key] = item
    return validate(raw, source, overridden)


def _apply_override(raw: dict[str, Any], item: str) -> tuple[str, Any]:
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"--set {item}", "", "expected key.path=value")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ScenarioError(f"--set {item}", key, "value is not valid YAML") from None
    node = raw
    parts = key.split(".")
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"--set {item}", ".".join(parts[: depth + 1]),
                                "is not a mapping, cannot set a key inside it")
        node = child
    node[parts[-1]] = value
    return key, value
