"""The excavator plant's hydraulics in the MuJoCo twin: stroke ends sending the pump over
relief, chambers that never fall below tank (let alone vapour) pressure, the flow balance,
truth channels in SI, and a start in static equilibrium."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, simulate_batch
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.excavator import build_plant, names
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.excavator.model import build_model, set_configuration, start_at_rest
from dtdc_twin.machines.excavator.plant import ExcavatorPlant
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.trajectory import Trajectory

EXCAVATOR = SCENARIOS_DIR / "excavator"
PARAMS = HydraulicParams()
P_T, P_R, Q_P = PARAMS.tank_pressure, PARAMS.relief_pressure, PARAMS.pump_flow
AREAS = np.array([PARAMS.piston_area, PARAMS.annulus_area])


def truth(plant: ExcavatorPlant, group: str) -> dict[str, np.ndarray]:
    """One truth group of the plant now, channel → (n,)."""
    start = 0
    for name, channels in plant.truth_groups.items():
        if name == group:
            values = plant.truth()[:, start:start + len(channels)]
            return dict(zip(channels, values.T, strict=True))
        start += len(channels)
    raise KeyError(group)


def balance(flow: np.ndarray) -> np.ndarray:
    """Q_p − (Σ |Q_i| + Q_b + Q_r − Q_m) / Q_p of `truth/flow` rows (N, 6)."""
    return np.abs(Q_P - (np.abs(flow[:, :3]).sum(axis=1) + flow[:, 3] + flow[:, 4]
                         - flow[:, 5])) / Q_P


def test_every_stroke_end_sends_the_pump_over_relief() -> None:
    """Each valve held fully open in each direction for 6 s, alone, from home: each
    cylinder runs into its end of stroke and stops there; it takes no flow, the centre is
    shut, so the supply pressure rises to P_T + P_r and all of Q_p goes over relief; the
    inlet chamber is at the supply pressure, the outlet at tank."""
    sc = scenario.load(EXCAVATOR / "hold_payload.yaml", ["plant.payload_mass=0"])
    commands = np.vstack([np.eye(3), -np.eye(3)])
    plant = build_plant([sc.plant] * 6, sc.period, None, ["test"] * 6)
    plant.reset()
    for _ in range(round(6.0 / sc.period)):
        plant.advance(commands, np.ones(6, dtype=bool))
    ranges = np.array([plant.model.joint(j).range for j in names.SLIDES])
    ends = np.concatenate([ranges[:, 1], ranges[:, 0]])
    cylinder = np.tile(np.arange(3), 2)
    rows = np.arange(6)
    np.testing.assert_array_equal(plant._act[rows, cylinder], ends)  # the oil volume: full
    np.testing.assert_allclose(plant.measure()[rows, cylinder], ends, atol=2e-5)  # the rod
    state = plant._circuit
    np.testing.assert_array_equal(state.rod_velocity, 0.0)
    np.testing.assert_array_equal(state.cylinder_flow, 0.0)
    np.testing.assert_array_equal(state.supply_pressure, P_T + P_R)
    np.testing.assert_allclose(state.relief_flow, Q_P, rtol=1e-15)
    # the servo approaches full stroke exponentially: the centre is shut to 1e-16 of it
    np.testing.assert_allclose(state.bypass_flow, 0.0, atol=1e-30)
    inlet = np.where(commands > 0, state.pressure_a, state.pressure_b)[rows, cylinder]
    outlet = np.where(commands > 0, state.pressure_b, state.pressure_a)[rows, cylinder]
    np.testing.assert_array_equal(inlet, P_T + P_R)
    np.testing.assert_array_equal(outlet, P_T)
    assert np.abs(plant.qvel[:, plant._slides]).max() < 1e-6  # [m/s]
    pressure, flow = truth(plant, "pressure"), truth(plant, "flow")
    np.testing.assert_array_equal(pressure["supply"], P_T + P_R)  # [Pa], absolute
    np.testing.assert_allclose(flow["relief"], Q_P, rtol=1e-15)  # [m³/s]
    for name in ("boom", "stick", "bucket", "bypass", "makeup"):
        np.testing.assert_allclose(flow[name], 0.0, atol=1e-30)


@pytest.fixture(scope="module")
def levelling() -> list[Trajectory]:
    paths = [EXCAVATOR / f"{name}.yaml" for name in ("levelling_dt_tdc_0kg",
                                                      "levelling_dt_tdc_payload")]
    return simulate_batch([scenario.load(p) for p in paths], [str(p) for p in paths])


def test_chambers_stay_above_tank_pressure_and_the_flows_balance(
        levelling: list[Trajectory]) -> None:
    """The levelling pass, empty and with 0.2 kg: the boom lowers its overrunning load on
    the make-up check (about a third of the samples; there the old model's inlet chamber
    was below tank pressure), no chamber ever falls below P_T, let alone the vapour
    pressure, and the pump's flow balance holds to machine precision in every sample."""
    for trajectory in levelling:
        pressure, flow = trajectory["truth/pressure"], trajectory["truth/flow"]
        assert trajectory.series["truth/pressure"].channels == (
            "supply", "boom_a", "boom_b", "stick_a", "stick_b", "bucket_a", "bucket_b")
        assert pressure.min() >= P_T > PARAMS.vapour_pressure
        assert np.all(pressure[:, 0] <= P_T + P_R)
        assert 0.2 < np.mean(flow[:, 5] > 0.0) < 0.5
        assert balance(flow).max() < 1e-12
        assert np.all(flow[:, 4] == 0.0)  # the joystick layer keeps away from the ends


def test_closed_valves_hold_the_load_on_the_trapped_chambers() -> None:
    """At rest with the valves closed the chamber pressures carry the cylinder forces:
    (p_A − P_T) A_p − (p_B − P_T) A_a = F, one chamber at tank; from t = 0 on, at any
    payload the schema allows."""
    paths = [EXCAVATOR / "hold_payload.yaml"] * 3
    runs = simulate_batch([scenario.load(p, [f"plant.payload_mass={m}", "duration=1"])
                           for p, m in zip(paths, (0.0, 0.2, 2.0), strict=True)],
                          [str(p) for p in paths])
    for trajectory in runs:
        pressure = trajectory["truth/pressure"][:, 1:].reshape(-1, 3, 2) - P_T
        force = trajectory["truth/force"]
        np.testing.assert_allclose(pressure @ (AREAS * [1, -1]), force, rtol=1e-6,
                                   atol=1e-6)
        assert np.all(pressure.min(axis=2) == 0.0)
        assert np.abs(trajectory["truth/spool"]).max() < min(PARAMS.dead_zone)
        np.testing.assert_array_equal(trajectory["truth/flow"][:, :3], 0.0)


@pytest.mark.parametrize("payload", [0.0, 0.2, 2.0])
def test_start_at_rest_is_a_static_equilibrium(payload: float) -> None:
    """`start_at_rest` at home: no acceleration, the servos carrying the cylinder forces
    of the rigid static balance, the hinge angles kept; 2 s of MuJoCo at zero ctrl move
    the tip by less than a nanometre."""
    m = build_model(payload)
    d = mujoco.MjData(m)
    set_configuration(m, d, np.array([0.25, -1.65, -0.6]))
    hinges = d.qpos[[m.joint(j).qposadr[0] for j in names.HINGES]].copy()
    forces = start_at_rest(m, d)
    assert np.abs(d.qacc).max() <= 1e-9
    np.testing.assert_array_equal(d.qpos[[m.joint(j).qposadr[0] for j in names.HINGES]],
                                  hinges)
    np.testing.assert_allclose(d.actuator_force, forces, rtol=1e-12)
    tip = d.site(names.TIP).xpos.copy()
    mujoco.mj_step(m, d, nstep=2000)
    assert np.linalg.norm(d.site(names.TIP).xpos - tip) < 1e-9


def test_hold_drifts_less_than_a_micrometre_from_t0_at_any_payload() -> None:
    """The hold scenario (valves closed by the DT-TDC, 10 s) at 0, 0.2 and 2 kg, the
    heaviest payload the schema allows: the tip stays within 1 µm of where it started,
    from the first sample on (before the equilibrium start, 2 kg dropped it 0.73 mm in the
    first 0.02 s)."""
    path = EXCAVATOR / "hold_payload.yaml"
    runs = simulate_batch([scenario.load(path, [f"plant.payload_mass={m}"])
                           for m in (0.0, 0.2, 2.0)], [str(path)] * 3)
    for trajectory in runs:
        tip = trajectory["truth/tip"][:, :2]
        assert np.linalg.norm(tip - tip[0], axis=1).max() < 1e-6  # [m]
        assert trajectory.status == "converged"


def test_a_pose_the_cylinders_cannot_hold_is_refused() -> None:
    """Raised and stretched out with 2 kg in the bucket the boom would need 236 N, more than
    its 201 N (10 bar on the piston): no equilibrium to start in, one line naming the key."""
    sc = scenario.load(EXCAVATOR / "hold_payload.yaml",
                       ["plant.payload_mass=2", "plant.q0=[0.83, -0.9, -0.32]"])
    with pytest.raises(ScenarioError, match=r"plant\.q0: the cylinders cannot hold this pose "
                       r"at rest: they would need \[23\d\.\d, .* N, beyond their force "
                       r"range \[\[-150\.8, 201\.1\].*\(q0 = \[0\.83, -0\.9, -0\.32\] rad, "
                       r"payload 2\.0 kg\)"):
        assemble(sc, "hold.yaml")
    assemble(scenario.load(EXCAVATOR / "hold_payload.yaml",
                           ["plant.payload_mass=0.2", "plant.q0=[0.83, -0.9, -0.32]"]), "hold")
