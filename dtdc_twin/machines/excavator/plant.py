"""The small-scale excavator in MuJoCo, driven through its hydraulic truth model."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType

import mujoco
import numpy as np

from dtdc_twin.machines.excavator import names
from dtdc_twin.machines.excavator.hydraulics import (
    CircuitState,
    HydraulicCircuit,
    HydraulicParams,
    ServoBank,
)
from dtdc_twin.machines.excavator.model import build_model, home_angles, set_configuration
from dtdc_twin.machines.mujoco_plant import MujocoPlant
from dtdc_twin.plant import Vector
from dtdc_twin.reference import LinearReference
from dtdc_twin.signals import Signal
from dtdc_twin.trajectory import Series, Trajectory

_BAR = 1e5
_L_PER_MIN = 1e3 * 60.0


class ExcavatorPlant(MujocoPlant):
    """Boom, stick and bucket cylinders fed by one pump through servo-positioned valves.

    Per control period the PWM commands u ∈ [−1, 1]³ are held; every hydraulic substep the
    servos move the spools (`ServoBank`), the circuit gives the rod velocities for the
    spools and the current cylinder forces (`HydraulicCircuit`), and those become the
    ``intvelocity`` actuators' ctrl, which integrate them into stroke: the cylinders do
    not sag, load and gravity change their speed, the pump's flow is shared. An optional
    external force acts at the bucket tip (a digging resistance).

    Measured: the three cylinder strokes [m] (linear displacement sensors). Tracked (truth):
    the bucket's Cartesian velocity (V_x, V_z [m/s] of the tip, Ω [rad/s] of the bucket).

    Args:
      payload_mass: point mass in the bucket [kg].
      q0: initial hinge angles [rad], (3,).
      period: control period [s] (50 Hz PWM frame: 0.02 s).
      hydraulics: the hydraulic truth parameters.
      substeps: hydraulic updates per period (dividing the period's physics steps).
      load_time_constant: τ_p [s] of the pressure build-up: the valve sees the cylinder
        force through a first-order lag (the oil and hose compliance), not the stiff
        position servo's instantaneous force, whose ringing would otherwise drive the
        force-to-flow loop into a limit cycle at the substep rate.
      tip_force: world (x, z) force signals [N] at the bucket tip, or None.
      filter_time_constant: sensor low-pass τ_f [s] or None.
    """

    input_names: tuple[str, ...] = ("u_boom", "u_stick", "u_bucket")
    sensor_names: tuple[str, ...] = ("s_boom", "s_stick", "s_bucket")
    tracked_names: tuple[str, ...] = ("vx", "vz", "omega")
    #: the metrics `analyse` adds to a run's summary
    metric_names: tuple[str, ...] = (
        "peak_path_error", "peak_levelling_error", "peak_bucket_angle_drift",
        "peak_loop_violation", *(f"rms_velocity_error_{c}" for c in names.HINGES))
    #: plot views for recordings and figures: title → series
    views: tuple[tuple[str, tuple[str, ...]], ...] = (
        ("Bucket velocity vs joystick", ("tracked", "desired", "input")),
        ("Cylinder velocity: set point, measured, true",
         ("controller/setpoint", "controller/velocity", "truth/cylinder_velocity")),
        ("PWM command and spool", ("control", "truth/spool")),
        ("Tip path vs commanded", ("path/tip", "path/commanded")),
        ("Path error", ("path/error",)),
        ("Flows [L/min]", ("truth/flow",)),
        ("Pressures [bar]", ("truth/pressure",)),
        ("External force and δ̂", ("truth/disturbance", "controller/delta_hat")),
    )
    truth_groups: Mapping[str, tuple[str, ...]] = MappingProxyType({
        "disturbance": ("fx", "fz"),  # external force at the tip [N]
        "cylinder_velocity": ("boom", "stick", "bucket"),  # [m/s]
        "spool": ("boom", "stick", "bucket"),  # servo / spool positions [-]
        "flow": ("boom", "stick", "bucket"),  # into the cylinders [L/min]
        "pressure": ("supply", "boom", "stick", "bucket"),  # supply and load pressures [bar]
        "force": ("boom", "stick", "bucket"),  # cylinder forces [N]
        "tip": ("x", "z", "phi"),  # bucket tip [m] and bucket angle [rad]
        "constraint": ("loop_violation",),  # largest loop-closure error [m]
    })

    def __init__(self, payload_mass: float, q0: Sequence[float] | None, period: float,
                 hydraulics: HydraulicParams, substeps: int, load_time_constant: float,
                 tip_force: tuple[Signal | None, Signal | None] | None,
                 filter_time_constant: float | None) -> None:
        model = build_model(payload_mass)
        nstep = round(period / model.opt.timestep)
        if substeps < 1 or nstep % substeps:
            raise ValueError(f"hydraulic substeps {substeps} must divide the {nstep} physics "
                             "steps of a period")
        super().__init__(model, period, names.STROKE_SENSORS, filter_time_constant,
                         max_chunk=nstep // substeps)
        self.q0 = home_angles(model) if q0 is None else np.asarray(q0, dtype=float)
        self.servos = ServoBank(hydraulics)
        self.circuit = HydraulicCircuit(hydraulics)
        self.tip_force = tip_force
        self.load_time_constant = load_time_constant
        self._slides = np.array([model.joint(j).dofadr[0] for j in names.SLIDES])
        self._hinges = np.array([model.joint(j).dofadr[0] for j in names.HINGES])
        self._hinge_qpos = np.array([model.joint(j).qposadr[0] for j in names.HINGES])
        self._tip = model.site(names.TIP).id
        self._bucket = model.body(names.BUCKET).id
        assert model.neq == len(names.LOOPS)  # _loop_violation reads all equality rows
        self._u = np.zeros(3)
        self._velocity = np.zeros(6)
        self.u_min, self.u_max = -np.ones(3), np.ones(3)  # normalised PWM

    def analyse(self, trajectory: Trajectory, reference: LinearReference
                ) -> tuple[dict[str, float], dict[str, Series]]:
        """The excavator's own metrics and path series (`excavator_analysis`)."""
        return excavator_analysis(trajectory, reference)

    def _initial_state(self) -> None:
        set_configuration(self.model, self.data, self.q0)
        self.servos.reset()
        self._circuit: CircuitState = self.circuit.solve(np.zeros(3), np.zeros(3))
        self._load = self.data.actuator_force.copy()

    def _apply(self, u: Vector) -> None:
        self._u = np.clip(u, -1.0, 1.0)

    def _before_chunk(self, n: int) -> None:
        m, d = self.model, self.data
        dt = n * m.opt.timestep
        spool = self.servos.advance(self._u, dt)
        self._load += (1.0 - np.exp(-dt / self.load_time_constant)) * (d.actuator_force
                                                                        - self._load)
        self._circuit = self.circuit.solve(spool, self._load)
        d.ctrl[:] = self._circuit.rod_velocity
        if self.tip_force is not None:
            fx, fz = self._tip_force(d.time)
            d.qfrc_applied[:] = 0.0
            mujoco.mj_applyFT(m, d, np.array([fx, 0.0, fz]), np.zeros(3),
                              d.site_xpos[self._tip], self._bucket, d.qfrc_applied)

    def _tip_force(self, t: float) -> tuple[float, float]:
        """The external (x, z) force at the tip at time t [N], held over a substep."""
        if self.tip_force is None:
            return 0.0, 0.0
        fx, fz = (0.0 if s is None else float(s(t)) for s in self.tip_force)
        return fx, fz

    def tracked(self) -> Vector:
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._tip,
                                 self._velocity, 0)
        omega = float(self.data.qvel[self._hinges].sum())
        return np.array([self._velocity[3], self._velocity[5], omega])

    def truth(self) -> Vector:
        d, c = self.data, self._circuit
        fx, fz = self._tip_force(d.time)
        x, _, z = d.site_xpos[self._tip]
        phi = float(d.qpos[self._hinge_qpos].sum())
        violation = _loop_violation(d)
        return np.concatenate([
            [fx, fz], d.qvel[self._slides], self.servos.position,
            c.metering_flow * np.sign(c.rod_velocity) * _L_PER_MIN,
            [c.supply_pressure / _BAR], c.load_pressure / _BAR, d.actuator_force,
            [x, z, phi], [violation]])


def excavator_analysis(trajectory: Trajectory, reference: LinearReference
                       ) -> tuple[dict[str, float], dict[str, Series]]:
    """The excavator's figures of merit and path series, from the truth.

    - the bucket path against the commanded one, tip(0) + Σ T·v_d (v_d the desired
      Cartesian velocity): the peak distance in the arm plane, the peak vertical deviation
      (the levelling error of a horizontal stroke) and the bucket-angle drift [rad];
    - per cylinder, the RMS of the true velocity against the joystick set points passed
      through the desired velocity dynamics [m/s];
    - the peak loop-closure violation [m].

    Series: ``path/tip`` and ``path/commanded`` (x, z [m]), ``path/error`` (x, z [m],
    φ [rad]).
    """
    T = reference.period
    tip, desired = trajectory["truth/tip"], trajectory["desired"]
    commanded = tip[0] + np.vstack([np.zeros((1, 3)), np.cumsum(desired[:-1], axis=0) * T])
    path = tip - commanded
    series = {"path/tip": Series(("x", "z"), tip[:, :2]),
              "path/commanded": Series(("x", "z"), commanded[:, :2]),
              "path/error": Series(("x", "z", "phi"), path)}
    out = {
        "peak_path_error": float(np.max(np.hypot(path[:, 0], path[:, 1]))),
        "peak_levelling_error": float(np.max(np.abs(path[:, 1]))),
        "peak_bucket_angle_drift": float(np.max(np.abs(path[:, 2]))),
        "peak_loop_violation": float(np.max(trajectory["truth/constraint"])),
    }
    if "controller/setpoint" in trajectory.series:
        velocity = trajectory["truth/cylinder_velocity"]
        target = reference.simulate(trajectory["controller/setpoint"], velocity[0])
        rms = np.sqrt(np.mean((velocity - target) ** 2, axis=0))
        out |= {f"rms_velocity_error_{c}": float(e) for c, e in zip(names.HINGES, rms,
                                                                    strict=True)}
    return out, series


def _loop_violation(data: mujoco.MjData) -> float:
    """Largest violation of the loop closures [m]: MuJoCo puts the equality rows (here only
    the three `connect`s) first among the constraint rows, ``data.ne`` of them."""
    return float(np.max(np.abs(data.efc_pos[: data.ne]), initial=0.0))
