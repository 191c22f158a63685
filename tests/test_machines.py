"""A new machine is one spec and one registration: a toy machine runs through the same
scenario loading, assembly, stepping core and metrics as the shipped ones."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from types import MappingProxyType
from typing import Literal

import numpy as np
import pytest
from numpy.typing import NDArray

from dtdc_twin import machines, scenario
from dtdc_twin.assemble import simulate, simulate_batch, spec_of
from dtdc_twin.config import DiscreteTDCConfig, FirstOrderReferenceConfig, ScenarioBase, Strict
from dtdc_twin.controllers.base import ControlAffineModel
from dtdc_twin.controllers.dt_tdc import DiscreteTDC
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.spec import ChannelUnits, MachineSpec
from dtdc_twin.metrics import summarize
from dtdc_twin.reference import LinearReference
from dtdc_twin.simulation import Parts


class IntegratorConfig(Strict):
    kind: Literal["toy_integrator"]
    x0: float = 0.0


class IntegratorScenario(ScenarioBase):
    plant: IntegratorConfig
    controller: DiscreteTDCConfig
    reference: FirstOrderReferenceConfig


class Integrator:
    """ẋ = u + 0.5 held exactly over a period: the design model f = 0, B = 1 misses the
    constant 0.5, which the DT-TDC's δ estimate takes up after one sample."""

    input_names = ("u",)
    sensor_names = ("x",)
    tracked_names = ("x",)
    truth_groups = MappingProxyType({"disturbance": ("d",)})
    model = None

    def __init__(self, x0: Sequence[float], period: float) -> None:
        self.x0 = np.asarray(x0, dtype=float)[:, None]
        self.n, self.period = len(x0), period
        self.u_min, self.u_max = np.full(1, -np.inf), np.full(1, np.inf)
        self.reset()

    def reset(self) -> None:
        self.x = self.x0.copy()

    def measure(self) -> NDArray[np.float64]:
        return self.x.copy()

    tracked = measure

    def truth(self) -> NDArray[np.float64]:
        return np.full((self.n, 1), 0.5)

    def body_poses(self) -> None:
        return None

    def advance(self, u: NDArray[np.float64], active: NDArray[np.bool_]) -> None:
        self.x = np.where(active[:, None], self.x + self.period * (u + 0.5), self.x)


def build(scenarios: Sequence[ScenarioBase], sources: Sequence[str]) -> Parts:
    first = scenarios[0]
    reference = LinearReference.first_order(first.reference.time_constant, first.period,
                                            first.reference.discretization)
    model = ControlAffineModel(f=lambda x: np.zeros_like(x),
                               B=lambda x: np.ones((x.shape[0], 1, 1)))
    plant = Integrator([s.plant.x0 for s in scenarios], first.period)
    return Parts(plant, DiscreteTDC(model, reference), reference)


TOY = """
name: toy
plant: {kind: toy_integrator, x0: 0.2}
controller: {kind: dt_tdc}
reference: {kind: first_order, time_constant: 0.5, discretization: euler}
inputs: {x: {kind: step, time: 0.1, initial: 0.2, final: 1.0}}
period: 0.01
duration: 3
"""


@pytest.fixture
def toy_machine() -> Iterator[MachineSpec]:
    units = ChannelUnits(inputs={"u": "m/s"}, sensors={"x": "m"}, tracked={"x": "m"},
                         truth={"disturbance": ("m/s",)}, diagnostics={"delta_hat": ("m/s",)})
    spec = MachineSpec(kind="toy_integrator", scenario=IntegratorScenario, build=build,
                       units=units, error_scales={"x": 0.01}, headline=("peak_error_x",),
                       batch_keys=("plant.x0",))
    machines.register(spec)
    yield spec
    machines.unregister(spec.kind)


def test_a_registered_machine_runs_like_a_shipped_one(toy_machine: MachineSpec) -> None:
    assert "toy_integrator" in machines.kinds()
    sc = scenario.parse(TOY, "toy.yaml")
    assert isinstance(sc, IntegratorScenario) and spec_of(sc) is toy_machine
    trajectory = simulate(sc, "toy.yaml")
    # the plant is the design model up to the constant: e(1) = T·0.5 (δ(−1) = 0), then the
    # designed error dynamics e(k+1) = F e(k), F = 1 − T/τ, exactly
    e = trajectory["error"][:, 0]
    assert e[1] == pytest.approx(0.01 * 0.5, abs=1e-12)
    np.testing.assert_allclose(e[2:], (1 - 0.01 / 0.5) * e[1:-1], rtol=0, atol=1e-12)
    summary = summarize(trajectory, sc.metrics, toy_machine)
    assert summary.status == "converged"
    assert summary.units["peak_error_x"] == "m" and summary.units["control_peak_u"] == "m/s"
    assert trajectory.series["truth/disturbance"].units == ("m/s",)
    others = [scenario.parse(TOY, "toy.yaml", [f"plant.x0={x}"]) for x in (0.0, 0.4)]
    for alone, together in zip([simulate(s) for s in others], simulate_batch(others),
                               strict=True):
        np.testing.assert_array_equal(alone["tracked"], together["tracked"])


def test_its_scenarios_are_validated_by_its_own_types(toy_machine: MachineSpec) -> None:
    with pytest.raises(ScenarioError, match=r"controller\.kind: unknown kind 'pid' "
                                            r"\(allowed: dt_tdc\)"):
        scenario.parse(TOY, "toy.yaml", ["controller.kind=pid"])
    with pytest.raises(ScenarioError, match=r"plant\.mass: unknown key in plant"):
        scenario.parse(TOY, "toy.yaml", ["plant.mass=3"])


def test_an_unknown_machine_lists_the_registered_ones(toy_machine: MachineSpec) -> None:
    with pytest.raises(ScenarioError, match=r"plant\.kind: unknown kind 'crane' \(allowed: "
                                            r"first_order, two_link_arm, excavator, "
                                            r"toy_integrator\)"):
        scenario.parse(TOY, "toy.yaml", ["plant.kind=crane"])
