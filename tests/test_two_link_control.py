"""The paper's manipulator claims on the MuJoCo heavy arm (§4, Figs. 3–6): DT-TDC tracks
the reference-model trajectory whatever the payload, the baselines do not."""

from __future__ import annotations

import numpy as np
import pytest

from dtdc_twin import scenario
from dtdc_twin.assemble import assemble, spec_of
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.metrics import summarize
from dtdc_twin.paths import SCENARIOS_DIR
from tests.helpers import run_file

TWO_LINK = SCENARIOS_DIR / "two_link"
DT_TDC = TWO_LINK / "fig3_dt_tdc_0kg.yaml"
BASELINES = [TWO_LINK / "steps_pid_0kg.yaml", TWO_LINK / "steps_computed_torque_0kg.yaml"]
PAYLOADS = (0, 100, 300, 600, 1000)


def peak_errors(path: object, payloads: tuple[int, ...] = PAYLOADS) -> np.ndarray:
    out = []
    for mass in payloads:
        _, tr = run_file(path, f"plant.payload_mass={mass}")  # type: ignore[arg-type]
        assert tr.status != "diverged"
        out.append(np.abs(tr["error"]).max())
    return np.array(out)


@pytest.fixture(scope="module")
def dt_tdc_errors() -> np.ndarray:
    return peak_errors(DT_TDC)


def test_dt_tdc_error_stays_bounded_for_every_payload(dt_tdc_errors: np.ndarray) -> None:
    """Peak |q − q_d| ≤ 0.08 rad (the steps are 0.26 and 0.35 rad) from 0 to 1000 kg."""
    assert np.all(dt_tdc_errors < 0.08)


def test_dt_tdc_error_at_300_kg_within_factor_of_0_kg(dt_tdc_errors: np.ndarray) -> None:
    assert dt_tdc_errors[PAYLOADS.index(300)] < 3.5 * dt_tdc_errors[0]


@pytest.mark.parametrize("path", BASELINES, ids=lambda p: p.stem)
def test_baselines_error_grows_with_payload_and_exceeds_dt_tdc(
        path: object, dt_tdc_errors: np.ndarray) -> None:
    errors = peak_errors(path)
    assert np.all(np.diff(errors) > 0)
    assert np.all(errors > dt_tdc_errors)
    assert errors[-1] > 2 * dt_tdc_errors[-1]


def test_dt_tdc_converges_and_holds_through_a_payload_pickup() -> None:
    sc, tr = run_file(DT_TDC, "plant.payload_changes=[{time: 6.0, mass: 300.0}]")
    mass = tr["truth/payload"][:, 2]
    assert mass[tr.t < 6.0].max() == 0.0 and mass[tr.t >= 6.0].min() == 300.0
    assert tr.status == "converged"
    after = np.abs(tr["error"][tr.t >= 6.0]).max()
    assert 0.005 < after < 0.05  # the unknown 300 kg shows for a sample, and is absorbed
    summary = summarize(tr, sc.metrics, spec_of(sc))
    assert summary["final_error_q1"] < 0.005 and summary["final_error_q2"] < 0.005
    assert summary.units["final_error_q1"] == "rad"


@pytest.mark.parametrize("period", [0.005, 0.01, 0.02, 0.05, 0.1])
@pytest.mark.parametrize("payload", [0, 300])
def test_dt_tdc_is_stable_over_a_range_of_periods(period: float, payload: int) -> None:
    """Error grows about linearly with T, as ε ∝ T·(δ(k) − δ(k−1)) says."""
    _, tr = run_file(DT_TDC, f"period={period}", f"plant.payload_mass={payload}")
    assert tr.status == "converged"
    assert np.abs(tr["error"]).max() < 0.6 * period + 0.001


def test_manipulator_form_is_eqs_13_to_15() -> None:
    """u(k) = G(q) + D(q)[φ₂(k) − δ₂(k−1)], φ₂ = A_d1 q + A_d2 q̇ + B_d2 r,
    T·δ₂(k−1) = q̇(k) − q̇(k−1) − T·D⁻¹(u(k−1) − G), q̇ by differences."""
    sc = scenario.load(DT_TDC)
    controller = assemble(sc, str(DT_TDC)).controller
    controller.reset(1)
    assert isinstance(controller, FiniteDifferenceState)
    assert isinstance(controller.inner, DiscreteTDC)
    arm, T = PointMassArm.from_published(), sc.period
    wn, zeta = 2.0, 2.0
    rng = np.random.default_rng(0)
    q_prev, v_prev, u_prev, g_prev, d_prev = None, None, None, None, None
    for _ in range(6):
        q, r = rng.uniform([0.2, -1.5], [0.8, -0.8]), rng.uniform([0.2, -1.5], [0.8, -0.8])
        u = controller.step(q[None], r[None])[0]
        v = np.zeros(2) if q_prev is None else (q - q_prev) / T
        D, G = arm.mass_matrix(q[None])[0], arm.gravity(q[None])[0]
        delta2 = np.zeros(2) if v_prev is None else (
            (v - v_prev) / T - np.linalg.solve(d_prev, u_prev - g_prev))
        phi2 = -wn**2 * q - 2 * zeta * wn * v + wn**2 * r
        expected = np.clip(G + D @ (phi2 - delta2), [-2.5e5, -6e4], [2.5e5, 6e4])
        np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-6)
        q_prev, v_prev, u_prev, g_prev, d_prev = q, v, u, G, D


def test_period_must_divide_into_physics_steps() -> None:
    sc = scenario.load(DT_TDC, ["period=0.0505", "duration=5.05"])
    with pytest.raises(ScenarioError, match=r"^--set period=0\.0505: period: 0\.0505 s is not "
                       r"an integer multiple of the physics timestep 0\.001 s"):
        assemble(sc, str(DT_TDC))


def test_initial_pose_outside_the_joint_limits_is_refused() -> None:
    sc = scenario.load(DT_TDC, ["plant.q0=[1.5, -1.0]"])
    with pytest.raises(ScenarioError, match=r"plant\.q0: \[1\.5, -1\.0\] is outside the joint "
                       r"limits \(allowed: q1 in"):
        assemble(sc, str(DT_TDC))


def test_baselines_are_refused_on_the_first_order_plant() -> None:
    path = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
    with pytest.raises(ScenarioError, match=r"controller\.kind: unknown kind 'pid' "
                       r"\(allowed: dt_tdc, continuous_tdc, naive_tdc\)"):
        scenario.load(path, ["controller={kind: pid, kp: 1.0}"])


def test_dt_tdc_copes_with_filtered_noisy_quantized_sensors() -> None:
    """An analog low-pass (5 ms) before sampling, 0.2 mrad noise, 0.1 mrad encoder steps."""
    _, tr = run_file(DT_TDC, "plant.payload_mass=300", "sensors.lowpass_time_constant=0.005",
                     "sensors.noise_std=0.0002", "sensors.quantization=0.0001")
    assert tr.status == "converged"
    assert np.abs(tr["error"]).max() < 0.04
    assert not np.array_equal(tr["measured"], tr["tracked"])
