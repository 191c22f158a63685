"""The two-link arm's side of a calibration: its log columns (torques, joint angles), the keys
it fits (joint damping, Coulomb friction, payload) and its twin for an open-loop replay.

Under a constant torque the arm held above the horizontal is unstable (gravity's stiffness
is negative there: an error grows about e-fold per second on the published arm), so a log
is replayed in windows of `WINDOW` seconds, each from its own initial angles and rates,
fitted with the parameters (first guess: the measured angles and their central difference,
one-sided of second order at the first sample).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from dtdc_twin.calibration.logs import Column, LogSchema, MachineLog
from dtdc_twin.calibration.replay import KeySpec, Values, Vector
from dtdc_twin.config import ScenarioBase
from dtdc_twin.machines.two_link import names
from dtdc_twin.machines.two_link.config import TwoLinkScenario
from dtdc_twin.machines.two_link.model import build_model
from dtdc_twin.machines.two_link.plant import TwoLinkArmPlant
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plant import Plant

#: Replay window [s].
WINDOW = 1.0
#: How far beyond the joint range a measured angle may be [rad].
ANGLE_MARGIN = 0.05
#: How far the fitted initial angles [rad] and rates [rad/s] may be from their first guess.
STATE_RANGE = np.array([5e-4, 5e-4, 0.05, 0.05])
JOINT_LABELS = ("boom", "stick")


def _factor_bounds(initial: float) -> tuple[float, float]:
    return (initial / 3.0, initial * 3.0) if initial > 0 else (0.0, 1e4)


def _payload_bounds(initial: float) -> tuple[float, float]:
    return 0.0, 5000.0


KEYS: Mapping[str, KeySpec] = {
    "plant.joint_damping": KeySpec("plant.joint_damping", "N·m·s/rad", JOINT_LABELS,
                                   _factor_bounds, 100.0),
    "plant.joint_friction": KeySpec("plant.joint_friction", "N·m", JOINT_LABELS,
                                    _factor_bounds, 100.0),
    "plant.payload_mass": KeySpec("plant.payload_mass", "kg", None, _payload_bounds, 100.0),
}


class TwoLinkReplay:
    """The arm's `dtdc_twin.calibration.replay.Machine`."""

    kind = "two_link_arm"
    keys = KEYS
    window = WINDOW
    output_unit = "mrad"
    output_factor = 1e3
    state_names = ("q1", "q2", "q1_dot", "q2_dot")
    state_scale = np.array([1e-3, 1e-3, 1e-2, 1e-2])

    def __init__(self) -> None:
        model = build_model()
        self.timestep = float(model.opt.timestep)
        dofs = [model.joint(j).dofadr[0] for j in names.JOINTS]
        self._defaults = {"plant.joint_damping": tuple(model.dof_damping[dofs].tolist()),
                          "plant.joint_friction": tuple(model.dof_frictionloss[dofs].tolist())}
        self._joint_range = model.jnt_range[[model.joint(j).id for j in names.JOINTS]].copy()
        self._torque_range = model.actuator_ctrlrange.copy()
        self._arm = PointMassArm.from_published()

    def schema(self, base: ScenarioBase) -> LogSchema:
        return LogSchema(
            machine=self.kind,
            inputs=tuple(Column(f"tau{i + 1}", "N·m", lo, hi, "the motor's torque range")
                         for i, (lo, hi) in enumerate(self._torque_range)),
            outputs=tuple(Column(f"q{i + 1}", "rad", lo - ANGLE_MARGIN, hi + ANGLE_MARGIN,
                                 f"the joint range ±{ANGLE_MARGIN:g} rad")
                          for i, (lo, hi) in enumerate(self._joint_range)),
            pressure=None,
            payload=Column("payload", "kg", 0.0, 5000.0, "the arm's payload range"))

    def values(self, base: ScenarioBase, source: str) -> dict[str, float | tuple[float, ...]]:
        assert isinstance(base, TwoLinkScenario)
        plant = base.plant
        return {
            "plant.joint_damping": plant.joint_damping or self._defaults["plant.joint_damping"],
            "plant.joint_friction": (plant.joint_friction
                                     or self._defaults["plant.joint_friction"]),
            "plant.payload_mass": plant.payload_mass,
        }

    def state_guess(self, log: MachineLog, start: int, stop: int) -> tuple[Vector, Vector,
                                                                         Vector]:
        q, T = log.y, log.period
        if start == 0:  # one-sided, second order
            rate = (-3.0 * q[0] + 4.0 * q[1] - q[2]) / (2.0 * T) if log.n_samples > 2 \
                else (q[1] - q[0]) / T
        else:
            rate = (q[min(start + 1, log.n_samples - 1)] - q[start - 1]) / (2.0 * T)
        z0 = np.concatenate([q[start], rate])
        return z0, z0 - STATE_RANGE, z0 + STATE_RANGE

    def build(self, base: ScenarioBase, source: str, values: Sequence[Values],
              payloads: Vector, states: Vector, period: float) -> Plant:
        assert isinstance(base, TwoLinkScenario)
        defaults = self.values(base, source)
        damping = [v.get("plant.joint_damping", defaults["plant.joint_damping"])
                   for v in values]
        friction = [v.get("plant.joint_friction", defaults["plant.joint_friction"])
                    for v in values]
        plant = TwoLinkArmPlant(payloads, states[:, :2], period, self._arm,
                                base.sensors.lowpass_time_constant, (),
                                np.array(damping, dtype=float), np.array(friction, dtype=float),
                                states[:, 2:])
        plant.reset()
        return plant

    def observe(self, plant: Plant) -> tuple[Vector, Vector | None]:
        return plant.measure(), None
