"""A sliding-mode joint controller for dtdc_twin's two-link heavy arm, written as a user's
plug-in: a pydantic model for its options, a controller class of dtdc_twin's protocol, and
the `ControllerPlugin` that the entry point in pyproject.toml names.

With the tracking error e = q − q_d, ė = q̇ − q̇_d and the integral sliding variable
s = ė + 2λe + λ²∫e (on s = 0 the error decays with a double pole at −λ), the law is
computed torque on the designer's point-mass model D(q), G(q) with a saturated reaching
term:

    u = G(q) + D(q)·(q̈_d − 2λ·ė − λ²·e − η·sat(s/φ)),  clipped to the actuators' range,

q̇ from first differences of the sampled angles, ∫e by the rectangle rule, (q_d, q̇_d) the
reference model's state driven by r from x_d(0) = (q(0), 0), q̈_d its acceleration.
Inside the boundary layer |s| < φ the reaching term is a PID on the error of gain η/φ;
outside it, η [rad/s²] bounds the correction. The integral takes up what the model
misses at rest (a payload's weight).

It is written for one run (``batched = False``: 1-D arrays); dtdc_twin steps one instance
per simulation of a batch.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.plugins import ControllerContext, ControllerPlugin

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class Options(BaseModel):
    """The scenario keys of ``controller: {kind: sliding_mode, ...}``.

    lam: λ [1/s], the sliding surface's double pole; eta: η [rad/s²], the reaching gain;
    phi: φ [rad/s], the boundary layer's width.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    lam: Positive = 3.0
    eta: Positive = 20.0
    phi: Positive = 1.0


class SlidingMode:
    """The law above for one run of the arm: y = (q1, q2) [rad], r = the joint set points
    [rad], u = (tau1, tau2) [N·m]."""

    batched = False
    channels = {"s": ("s1", "s2")}

    def __init__(self, context: ControllerContext) -> None:
        options = context.options
        assert isinstance(options, Options)
        self.period = context.period
        self.reference = context.reference
        self.lam, self.eta, self.phi = options.lam, options.eta, options.phi
        self.u_min, self.u_max = context.u_min, context.u_max
        self.arm = PointMassArm.from_published()  # the designer's model, not the plant
        self.reset()

    def reset(self) -> None:
        self.q_prev: np.ndarray | None = None
        self.x_d: np.ndarray | None = None
        self.integral = np.zeros(2)
        self.diagnostics = {"s": np.zeros(2)}

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        ref, T = self.reference, self.period
        if self.x_d is None or self.q_prev is None:
            self.x_d, q_dot = np.concatenate([y, np.zeros(2)]), np.zeros(2)
        else:
            q_dot = (y - self.q_prev) / T
        q_d, q_dot_d = self.x_d[:2], self.x_d[2:]
        q_ddot_d = (ref.A @ self.x_d + ref.B @ r)[2:]
        e, e_dot = y - q_d, q_dot - q_dot_d
        lam = self.lam
        s = e_dot + 2 * lam * e + lam**2 * self.integral
        D = self.arm.mass_matrix(y[None])[0]
        G = self.arm.gravity(y[None])[0]
        v = (q_ddot_d - 2 * lam * e_dot - lam**2 * e
             - self.eta * np.clip(s / self.phi, -1.0, 1.0))
        u = np.clip(G + D @ v, self.u_min, self.u_max)
        self.x_d = ref.F @ self.x_d + ref.G @ r
        self.q_prev = y
        self.integral = self.integral + T * e
        self.diagnostics = {"s": s}
        return u


PLUGIN = ControllerPlugin(factory=SlidingMode, options=Options, machines=("two_link_arm",),
                          description="sliding-mode joint control on the point-mass model")
