"""The machines a scenario can run, by their ``plant.kind``: one folder each, each exporting
one `MachineSpec` named ``SPEC``; `register` adds another."""

from __future__ import annotations

import importlib

from dtdc_twin.machines.spec import MachineSpec

#: The shipped machines: ``plant.kind`` → their package, imported on first use.
BUILTIN = {"first_order": "first_order", "two_link_arm": "two_link", "excavator": "excavator"}

_registry: dict[str, MachineSpec] = {}


def register(spec: MachineSpec) -> None:
    """Make `spec` runnable under its ``plant.kind`` (replacing one of the same kind)."""
    _registry[spec.kind] = spec


def unregister(kind: str) -> None:
    """Remove the machine of this ``plant.kind`` (a test's toy machine, say)."""
    _registry.pop(kind, None)


def find(kind: str) -> MachineSpec | None:
    """The machine of this ``plant.kind``, or None."""
    if kind not in _registry and kind in BUILTIN:
        spec = importlib.import_module(f"dtdc_twin.machines.{BUILTIN[kind]}").SPEC
        _registry[kind] = spec
    return _registry.get(kind)


def spec_of(kind: str) -> MachineSpec:
    """The machine of this ``plant.kind`` (a validated scenario's, so it exists)."""
    spec = find(kind)
    if spec is None:
        raise KeyError(f"no machine of plant kind {kind!r}")
    return spec


def kinds() -> tuple[str, ...]:
    """Every ``plant.kind`` there is: the shipped machines and the registered ones."""
    return tuple(dict.fromkeys([*BUILTIN, *_registry]))
