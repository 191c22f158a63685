"""The two-link arm's design model in the paper's manipulator form, for the DT-TDC."""

from __future__ import annotations

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Vector
from dtdc_twin.machines.two_link.payload_estimate import PayloadEstimate
from dtdc_twin.machines.two_link.point_mass import PointMassArm
from dtdc_twin.rows import rows_times


def manipulator_design_model(arm: PointMassArm, u_min: Vector | None = None,
                             u_max: Vector | None = None,
                             payload: PayloadEstimate | None = None) -> ControlAffineModel:
    """The paper's manipulator form (§4, eqs 10–11) of D(q) q̈ + G(q) = u + η, x = (q, q̇):

        f(x) = [x₂; −D(x₁)⁻¹ G(x₁)],  B(x) = [0; D(x₁)⁻¹],  B⁺ = [0  D(x₁)]

    With these and the Euler reference F = I + T·A, G = T·B_d (eq 12) the general DT-TDC is
    eqs (13)–(15): u = G + D[φ₂ − δ₂(k−1)]; with `discretization: exact` it is the same law
    with (F − I)/T in place of A.

    Shapes: x (n, 4) → f (n, 4), B (n, 4, 2), B⁺ (n, 2, 4). D⁻¹ = [[D22, −D12], [−D12, D11]]
    / det D per row (closed form, no factorisation), det D = D11 D22 − D12² > 0 as the
    point-mass model gives it. f, B and B⁺ of one sample share D, D⁻¹ and G, computed once
    for the latest x₁.

    Args:
      arm: the point-mass model giving D and G.
      u_min, u_max: actuator range [N·m], (2,), or None.
      payload: the estimated payload at the stick tip added to D and G (its current m̂ per
        simulation), or None (the paper's model).
    """
    cache: dict[bytes, tuple[Vector, Vector, Vector]] = {}

    def at(x: Vector) -> tuple[Vector, Vector, Vector]:
        """D(q) (n, 2, 2), D(q)⁻¹ (n, 2, 2), G(q) (n, 2) for the latest q = x₁ (and m̂)."""
        q = x[:, :2]
        key = q.tobytes() if payload is None else q.tobytes() + payload.mass.tobytes()
        if key not in cache:
            cache.clear()
            if payload is None:
                w = arm.terms(q)  # [D, adj D, det D, G]
                cache[key] = (w[:, :4].reshape(-1, 2, 2),
                              (w[:, 4:8] / w[:, 8:9]).reshape(-1, 2, 2), w[:, 9:])
            else:
                D, G = payload.inertia_and_gravity(q)
                adj = np.stack([D[:, 1, 1], -D[:, 0, 1], -D[:, 1, 0], D[:, 0, 0]], axis=1)
                det = D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] * D[:, 1, 0]
                cache[key] = (D, (adj / det[:, None]).reshape(-1, 2, 2), G)
        return cache[key]

    def f(x: Vector) -> Vector:
        _, D_inv, G = at(x)
        return np.concatenate([x[:, 2:], -rows_times(D_inv, G)], axis=1)

    def B(x: Vector) -> Vector:
        out = np.zeros((x.shape[0], 4, 2))
        out[:, 2:] = at(x)[1]
        return out

    def pinv(x: Vector) -> Vector:
        out = np.zeros((x.shape[0], 2, 4))
        out[:, :, 2:] = at(x)[0]
        return out

    return ControlAffineModel(f=f, B=B, pinv=pinv, u_min=u_min, u_max=u_max)
