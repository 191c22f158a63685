"""dtdc_twin: a MuJoCo digital twin of a hydraulic excavator arm under discrete-time TDC."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dtdc_twin.scenario import Scenario
    from dtdc_twin.trajectory import Trajectory

__version__ = "0.1.0"


def simulate(scenario: Scenario | str | Path, controller: Any = None, *,
             overrides: list[str] | tuple[str, ...] = (), poses: bool = False) -> Trajectory:
    """Run one scenario, a file or a loaded `Scenario`, with its own controller or with
    `controller`: an object of the controller protocol (`dtdc_twin.controllers.base`), or
    a single-run one declaring ``batched = False``; see `dtdc_twin.assemble.simulate`.

    `overrides`: ``key.path=value`` strings applied to the scenario (as ``--set``).
    """
    from dtdc_twin import assemble
    from dtdc_twin import scenario as scenarios

    if isinstance(scenario, str | Path):
        source = str(scenario)
        loaded = scenarios.load(scenario, list(overrides))
    else:
        source = "scenario"
        loaded = scenarios.with_overrides(scenario, list(overrides), source) \
            if overrides else scenario
    return assemble.simulate(loaded, source, poses=poses, controller=controller)
