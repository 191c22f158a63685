"""The batched engine: simulation i of a batch is the same run as alone, bit for bit; a
diverging simulation stops and keeps its data while the others go on."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, batch_signature, batches, simulate, simulate_batch
from dtdc_twin.errors import DtdcError
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.simulation import Simulation, run_batch
from dtdc_twin.trajectory import Trajectory

FIG2 = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
PICKUP = SCENARIOS_DIR / "two_link" / "pickup_300kg_dt_tdc.yaml"
PID = SCENARIOS_DIR / "two_link" / "steps_pid_300kg.yaml"
LEVELLING = SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"
DIGGING = SCENARIOS_DIR / "excavator" / "digging_pi.yaml"

ESTIMATE = "controller.payload_estimate={time_constant: 0.3}"
#: Per machine: the base scenario and, per simulation, overrides of the keys a batch varies.
VARIANTS = {
    "first_order": (FIG2, [
        ["plant.x0=0.0"],
        ["plant.x0=0.3", "sensors.noise_std=0.01", "seed=1"],
        ["plant.x0=-0.2", "sensors.noise_std=0.02", "sensors.quantization=0.001", "seed=2"],
        ["plant.x0=0.1", "seed=3", "sensors.noise_std=0.01"],
    ]),
    "two_link_dt_tdc": (PICKUP, [
        ["plant.payload_changes=[{time: 0.71, mass: 300}]"],
        ["plant.payload_mass=100", "plant.payload_changes=[{time: 1.02, mass: 600}]"],
        ["plant.q0=[0.4, -0.9]", "sensors.noise_std=1e-4", "seed=5",
         "plant.payload_changes=[{time: 0.2, mass: 50}, {time: 0.9, mass: 0}]"],
        ["plant.payload_changes=[]", "plant.payload_mass=1000"],
    ]),
    "two_link_payload_estimate": (PICKUP, [
        [ESTIMATE, "plant.payload_changes=[{time: 0.71, mass: 300}]"],
        [ESTIMATE, "plant.payload_mass=100", "sensors.noise_std=1e-4", "seed=5",
         "plant.payload_changes=[]"],
        [ESTIMATE, "plant.payload_changes=[]", "plant.payload_mass=1000"]]),
    "two_link_pid": (PID, [
        [], ["plant.payload_mass=0"], ["plant.payload_mass=600", "seed=4",
                                        "sensors.quantization=1e-4"],
        ["plant.joint_damping=[2.0e4, 2.0e3]", "plant.joint_friction=[1.0e3, 3.0e3]"],
        ["plant.joint_friction=[0.0, 500.0]"]]),
    "excavator_dt_tdc": (LEVELLING, [
        [],
        ["plant.payload_mass=0.2", "plant.hydraulics.pump_flow=1.0e-5"],
        ["plant.hydraulics.dead_zone=[0.25, 0.1, 0.3]",
         "plant.hydraulics.servo_time_constant=0.08", "sensors.noise_std=1e-5", "seed=9"],
        ["plant.q0=[0.45, -1.2, -1.0]", "plant.hydraulics.relief_pressure=8e5"],
        ["plant.payload_mass=2.0", "plant.hydraulics.tank_pressure=1.5e5",
         "plant.hydraulics.vapour_pressure=2e3"],
    ]),
    "excavator_pi_digging": (DIGGING, [
        [], ["plant.payload_mass=0.1", "plant.hydraulics.pump_flow=7e-6"]]),
}


def assert_same_run(a: Trajectory, b: Trajectory) -> None:
    assert a.series.keys() == b.series.keys()
    for name in a.series:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert (a.status, a.diverged_at, a.metrics) == (b.status, b.diverged_at, b.metrics)
    if a.body_poses is not None or b.body_poses is not None:
        np.testing.assert_array_equal(a.body_poses, b.body_poses)


@pytest.mark.parametrize("machine", list(VARIANTS))
def test_each_simulation_of_a_batch_is_the_run_alone(machine: str) -> None:
    path, variants = VARIANTS[machine]
    scenarios = [scenario.load(path, [*v, "duration=1.6", "metrics.transient=0.5"])
                 for v in variants]
    assert len(batches(scenarios)) == 1  # they do share one batch
    together = run_batch(assemble(scenarios, [str(path)] * len(scenarios)), poses=True)
    for sc, trajectory in zip(scenarios, together, strict=True):
        assert_same_run(trajectory, simulate(sc, str(path), poses=True))
    assert len({tr["tracked"].tobytes() for tr in together}) == len(scenarios)


def test_a_diverging_simulation_stops_and_the_others_go_on() -> None:
    scenarios = [scenario.load(FIG2, [f"sensors.noise_std={s}", "seed=1",
                                      "metrics.max_abs_error=1"]) for s in (0.0, 5.0, 0.002)]
    runs = simulate_batch(scenarios)
    calm, wild, noisy = runs
    assert wild.status == "diverged" and wild.diverged_at is not None
    assert wild.t[-1] == wild.diverged_at < calm.t[-1]
    assert "max_abs_error" in wild.reason
    assert all(len(s.values) == len(wild.t) for s in wild.series.values())
    assert calm.status == noisy.status == "converged"
    assert_same_run(calm, simulate(scenarios[0]))
    assert_same_run(noisy, simulate(scenarios[2]))


def test_scenarios_that_differ_elsewhere_go_to_separate_batches() -> None:
    a = scenario.load(FIG2)
    b = scenario.load(FIG2, ["plant.x0=0.5", "seed=3", "name=other"])
    c = scenario.load(FIG2, ["controller.gain=0.2"])
    assert batch_signature(a) == batch_signature(b) != batch_signature(c)
    assert batches([a, c, b]) == [[0, 2], [1]]
    with pytest.raises(DtdcError, match="cannot share a batch"):
        assemble([a, c])
    runs = simulate_batch([a, c, b])
    assert_same_run(runs[1], simulate(c))


def test_the_parts_of_a_simulation_must_agree_on_the_period() -> None:
    good = assemble(scenario.load(FIG2))
    other = assemble(scenario.load(FIG2, ["period=0.02"]))
    with pytest.raises(DtdcError, match="disagree on the control period"):
        Simulation(good.plant, other.controller, good.reference, good.inputs, good.period,
                   good.sensors, good.judge)
