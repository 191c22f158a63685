"""The small-scale excavator in MuJoCo, driven through its hydraulic truth model."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from dtdc_twin.errors import ModelError, ParameterError
from dtdc_twin.machines.excavator import names
from dtdc_twin.machines.excavator.hydraulics import (
    CircuitState,
    HydraulicCircuit,
    HydraulicParams,
    ServoBank,
)
from dtdc_twin.machines.excavator.model import (
    build_model,
    home_angles,
    set_configuration,
    start_at_rest,
)
from dtdc_twin.machines.mujoco_plant import MujocoPlant
from dtdc_twin.plant import Vector
from dtdc_twin.signals import Signal


class ExcavatorPlant(MujocoPlant):
    """Boom, stick and bucket cylinders fed by one pump through servo-positioned valves;
    n simulations, each with its own payload, initial pose and hydraulic parameters.

    Per control period the PWM commands u ∈ [−1, 1]³ are held; every hydraulic substep the
    servos move the spools (`ServoBank`), the circuit gives the rod velocities and chamber
    pressures for the spools, the cylinder forces and strokes (`HydraulicCircuit`), and
    the velocities become the ``intvelocity`` actuators' ctrl, which integrate them into
    stroke: the cylinders do not sag, load and gravity change their speed, the pump's flow
    is shared, a cylinder at its end of stroke takes no flow. The strokes the circuit gets
    are the actuator states, the strokes the cylinders' oil volumes give (MuJoCo clamps
    them to the stroke range, exactly at its ends; the rod itself stays short of an end by
    the oil column's compression under the load, F/kp ≤ 67 µm). Each simulation starts at
    rest in static equilibrium (`model.start_at_rest`): the servos, the pressure lag and
    the loop closures already carry the load, so that nothing settles at t = 0. An
    optional external force acts at the bucket tip (a digging resistance).

    Measured: the three cylinder strokes [m] (linear displacement sensors). Tracked (truth):
    the bucket's Cartesian velocity (V_x, V_z [m/s] of the tip, Ω [rad/s] of the bucket).

    Args:
      payload_mass: point mass in the bucket per simulation [kg], (n,).
      q0: initial hinge angles per simulation [rad], (3,) each; None: the `home` keyframe.
      period: control period [s] (50 Hz PWM frame: 0.02 s).
      hydraulics: the hydraulic truth parameters of each simulation.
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
    truth_groups: Mapping[str, tuple[str, ...]] = MappingProxyType({
        "disturbance": ("fx", "fz"),  # external force at the tip [N]
        "cylinder_velocity": ("boom", "stick", "bucket"),  # [m/s]
        "spool": ("boom", "stick", "bucket"),  # servo / spool positions [-]
        # [m³/s]: into each cylinder's inlet chamber, signed as its rod velocity (positive
        # into the cap side); through the centre passage, the relief valve, and the
        # make-up checks (all three cylinders) from tank.
        "flow": ("boom", "stick", "bucket", "bypass", "relief", "makeup"),
        # absolute [Pa]: the pump's supply, and each cylinder's cap side (a) and rod side (b).
        "pressure": ("supply", "boom_a", "boom_b", "stick_a", "stick_b", "bucket_a",
                     "bucket_b"),
        "force": ("boom", "stick", "bucket"),  # cylinder forces [N]
        "tip": ("x", "z", "phi"),  # bucket tip [m] and bucket angle [rad]
        "constraint": ("loop_violation",),  # largest loop-closure error [m]
    })

    def __init__(self, payload_mass: ArrayLike, q0: Sequence[ArrayLike | None], period: float,
                 hydraulics: Sequence[HydraulicParams], substeps: int,
                 load_time_constant: float,
                 tip_force: tuple[Signal | None, Signal | None] | None,
                 filter_time_constant: float | None) -> None:
        self.payload_mass = np.asarray(payload_mass, dtype=float).reshape(-1)
        n = self.payload_mass.size
        model = build_model()
        super().__init__(model, n, period, names.SLIDES, filter_time_constant,
                         substeps=substeps)
        home = home_angles(model)
        self.q0 = np.array([home if q is None else np.asarray(q, dtype=float) for q in q0])
        self.servos = ServoBank(hydraulics)
        self.circuit = HydraulicCircuit(hydraulics,
                                        [model.joint(j).range for j in names.SLIDES])
        self.tip_force = tip_force
        self.load_time_constant = load_time_constant
        self._slides = np.array([model.joint(j).dofadr[0] for j in names.SLIDES])
        self._hinges = np.array([model.joint(j).dofadr[0] for j in names.HINGES])
        self._hinge_qpos = np.array([model.joint(j).qposadr[0] for j in names.HINGES])
        self._tip = model.site(names.TIP).id
        self._bucket = model.body(names.BUCKET).id
        self._payload = model.body(names.PAYLOAD).id
        self._rod_ends = np.array([model.site(s).id for s in names.ROD_ENDS])
        self._rod_pins = np.array([model.site(s).id for s in names.ROD_PINS])
        assert model.neq == len(names.LOOPS)  # the loop closures are the only equalities
        sensor = model.sensor(names.TIP_VEL_SENSOR)
        self._tip_velocity = np.arange(sensor.adr[0], sensor.adr[0] + 3)
        self._act = self.batch.bind("act")
        self._force = self.batch.bind("actuator_force")
        self._site_xpos = self.batch.bind("site_xpos")
        self._xipos = self.batch.bind("xipos")
        self._sensordata = self.batch.bind("sensordata")
        self._xfrc = self.batch.bind("xfrc_applied")
        self._mass = self.batch.expand("body_mass")
        self._statics = copy.deepcopy(model)  # the scratch model, with each payload in turn
        self._scratch = mujoco.MjData(self._statics)
        self._u = np.zeros((n, 3))
        self.u_min, self.u_max = -np.ones(3), np.ones(3)  # normalised PWM

    def _set_masses(self) -> None:
        self._mass[:, self._payload] = self.payload_mass

    def _initial_state(self) -> None:
        m, d = self._statics, self._scratch
        for i in range(self.n):
            m.body_mass[self._payload] = self.payload_mass[i]
            mujoco.mj_setConst(m, d)  # as the batch's set_const: the constraints' impedance
            mujoco.mj_resetData(m, d)
            try:
                set_configuration(m, d, self.q0[i])
                start_at_rest(m, d)
            except ModelError as exc:
                raise ParameterError("q0", f"{exc} (q0 = {self.q0[i].tolist()} rad, "
                                     f"payload {self.payload_mass[i]} kg)",
                                     simulation=i) from None
            self.qpos[i], self.qvel[i], self._act[i] = d.qpos, d.qvel, d.act
        self.servos.reset()

    def reset(self, start: float = 0.0) -> None:
        super().reset(start)
        self._load = self._force.copy()  # the static forces: the pressures already built up
        self._circuit: CircuitState = self.circuit.solve(self.servos.position, self._load,
                                                         self._act)

    def _apply(self, u: Vector) -> None:
        self._u = np.clip(u, -1.0, 1.0)

    def _before_chunk(self, steps: int) -> None:
        dt = steps * self.model.opt.timestep
        spool = self.servos.advance(self._u, dt)
        self._load += (1.0 - np.exp(-dt / self.load_time_constant)) * (self._force
                                                                        - self._load)
        self._circuit = self.circuit.solve(spool, self._load, self._act)
        self.ctrl[:] = self._circuit.rod_velocity
        if self.tip_force is not None:
            force = np.zeros(3)
            force[[0, 2]] = self._tip_force(self.chunk_time)
            lever = self._site_xpos[:, self._tip] - self._xipos[:, self._bucket]
            self._xfrc[:, self._bucket, :3] = force
            self._xfrc[:, self._bucket, 3:] = np.cross(lever, force)

    def _tip_force(self, t: float) -> tuple[float, float]:
        """The external (x, z) force at the tip at time t [N], held over a substep."""
        if self.tip_force is None:
            return 0.0, 0.0
        fx, fz = (0.0 if s is None else float(s(t)) for s in self.tip_force)
        return fx, fz

    @property
    def supply_pressure(self) -> Vector:
        """P_s [Pa], (n,): the pump's outlet pressure of the last hydraulic update."""
        return self._circuit.supply_pressure.copy()

    def tracked(self) -> Vector:
        velocity = self._sensordata[:, self._tip_velocity]
        omega = self.qvel[:, self._hinges].sum(axis=1)
        return np.stack([velocity[:, 0], velocity[:, 2], omega], axis=1)

    def truth(self) -> Vector:
        c = self._circuit
        force = np.broadcast_to(self._tip_force(self.time), (self.n, 2))
        tip = self._site_xpos[:, self._tip]
        phi = self.qpos[:, self._hinge_qpos].sum(axis=1)
        violation = np.abs(self._site_xpos[:, self._rod_ends]
                           - self._site_xpos[:, self._rod_pins]).max(axis=(1, 2))
        return np.concatenate([
            force, self.qvel[:, self._slides], self.servos.position,
            c.cylinder_flow * np.sign(c.rod_velocity), c.bypass_flow[:, None],
            c.relief_flow[:, None], c.makeup_flow.sum(axis=1, keepdims=True),
            c.supply_pressure[:, None],
            np.stack([c.pressure_a, c.pressure_b], axis=2).reshape(self.n, 6), self._force,
            tip[:, [0, 2]], phi[:, None], violation[:, None]], axis=1)
