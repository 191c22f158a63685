"""Runs of one scenario over a grid of overridden keys, one result row per run."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import yaml

from dtdc_twin.errors import DtdcError, ScenarioError
from dtdc_twin.metrics import summarize
from dtdc_twin.runner import run
from dtdc_twin.scenario import Scenario, with_overrides


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``key.path=v1,v2,…`` strings → key → values (each value parsed as YAML; commas
    inside brackets or braces belong to the value: ``kp=[1, 2],[3, 4]``)."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip() or not text.strip():
            raise ScenarioError(f"--grid {item}", "", "expected key.path=v1,v2,...")
        try:
            grid[key.strip()] = [yaml.safe_load(v) for v in _split_top_level(text)]
        except yaml.YAMLError:
            raise ScenarioError(f"--grid {item}", key, "values are not valid YAML") from None
    return grid


def points(grid: Mapping[str, Sequence[Any]]) -> Iterator[dict[str, Any]]:
    """Every combination of the grid's values, first key slowest."""
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def variants(scenario: Scenario, grid: Mapping[str, Sequence[Any]],
             source: str) -> list[tuple[dict[str, Any], Scenario]]:
    """Every grid point with its validated scenario; a bad key or value raises
    `ScenarioError` before anything runs."""
    return [(point, with_overrides(scenario, [f"{k}={_yaml(v)}" for k, v in point.items()],
                                   source))
            for point in points(grid)]


def sweep(scenario: Scenario, grid: Mapping[str, Sequence[Any]], source: str,
          on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run `scenario` at every grid point; a run that fails or diverges is a row with its
    status, never an exception. Rows: the grid values, then the `Summary` fields."""
    rows = []
    for point, variant in variants(scenario, grid, source):
        row: dict[str, Any] = dict(point)
        try:
            row.update(summarize(run(variant, source), variant.metrics).as_dict())
        except DtdcError as exc:
            row["status"] = f"error: {exc}"
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def _yaml(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def _split_top_level(text: str) -> list[str]:
    """Split at the commas that are not inside [] or {}."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(text):
        depth += (char in "[{") - (char in "]}")
        if char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [*parts, text[start:]]
