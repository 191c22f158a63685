"""Helpers shared by the tests."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import simulate
from dtdc_twin.calibration import fit
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.trajectory import Trajectory

FIRST_ORDER = SCENARIOS_DIR / "first_order"
EXCAVATOR = SCENARIOS_DIR / "excavator"


def run_file(path: Path, *overrides: str) -> tuple[scenario.Scenario, Trajectory]:
    sc = scenario.load(path, list(overrides))
    return sc, simulate(sc, str(path))


def assert_recovered_within_intervals(result: fit.Calibration, true: Mapping[str, float]
                                      ) -> None:
    """Every fitted parameter within 5 % of its true value and inside its 95 % interval;
    the hold-out residual at least 10× lower after the fit."""
    for estimate in result.estimates:
        value = true[estimate.parameter.label]
        assert estimate.fitted is not None and estimate.interval is not None
        assert estimate.fitted == pytest.approx(value, rel=0.05), estimate.parameter.label
        assert abs(estimate.fitted - value) <= estimate.interval, estimate.parameter.label
    assert result.holdout is not None
    assert result.holdout.total_after * 10 <= result.holdout.total_before
