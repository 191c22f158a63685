"""Helpers shared by the tests."""

from __future__ import annotations

from pathlib import Path

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.trajectory import Trajectory

FIRST_ORDER = SCENARIOS_DIR / "first_order"
EXCAVATOR = SCENARIOS_DIR / "excavator"


def run_file(path: Path, *overrides: str) -> tuple[scenario.Scenario, Trajectory]:
    sc = scenario.load(path, list(overrides))
    return sc, simulate(sc, str(path))
