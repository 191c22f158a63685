"""The DT-TDC's error feedback K, designed from the error dynamics it asks for (paper eq 6).

The general law asks x̂(k+1) − x_d(k+1) = (F + K) e(k), but u = B⁺ρ only reaches range(B):
with P = B B⁺ the projector on it, B⁺ K = B⁺ P K, so only P K acts and the rows of the
error outside range(B) evolve as the design model makes them. Two structures of the
closed loop, with δ(k) = δ(k−1) and the reference at rest:

- full state measured (the Euler design model itself): e(k+1) = (F + K) e(k), K = P K;
- positions measured, x = (q, v) with v(k) = [q(k) − q(k−1)]/T (`FiniteDifferenceState`):
  the velocity rows are set, e_v(k+1) = (F + K)_v e(k), and the position rows follow from
  the definition of v, e_q(k+1) = e_q(k) + T e_v(k+1) (not Euler's e_q + T e_v(k));
  range(B) must be the velocity rows.

Both are x(k+1) = (Φ + Ψ L) e(k) with L free (the acting part of K), so the requested poles
are placed on (Φ, Ψ), channel by channel: the reference's channels are decoupled (one
tracked output and its rates each, e.g. (q_i, q̇_i)), and so must range(B) be.

range(B) is taken at x = 0 and assumed the same at every state, as in the manipulator form
(B = [0; D⁻¹]: the velocity rows at every pose) and in eq 16 (B = I/T).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtdc_twin.controllers.base import ControlAffineModel, Matrix
from dtdc_twin.errors import ParameterError
from dtdc_twin.reference import LinearReference

#: Relative size of a part of K outside range(B) that counts as none.
_TOLERANCE = 1e-9


def input_range(model: ControlAffineModel, nx: int) -> Matrix:
    """An orthonormal basis of range(B(x)) at x = 0, (nx, r), r = rank B."""
    B = np.asarray(model.B(np.zeros((1, nx))), dtype=float)[0]
    U, s, _ = np.linalg.svd(B, full_matrices=False)
    basis = U[:, s > _TOLERANCE * max(float(s.max(initial=0.0)), 1.0)]
    return np.where(np.abs(basis) > _TOLERANCE, basis, 0.0)  # rows B never reaches: 0


def acting_gain(gain: Matrix, basis: Matrix, names: Sequence[str]) -> Matrix:
    """K checked to lie in range(B) (the columns of `basis`, (nx, r)): only P K acts, so a
    K with a part outside is refused (`ParameterError` on ``gain``) rather than silently
    cut; `names` name the state rows in the message."""
    outside = gain - basis @ (basis.T @ gain)
    scale = max(float(np.abs(gain).max(initial=0.0)), 1.0)
    rows = [names[int(i)] for i in np.flatnonzero(np.abs(outside).max(axis=1) > _TOLERANCE * scale)]
    if rows:
        raise ParameterError("gain", f"the rows {', '.join(rows)} of K lie outside range(B) "
                             "and cannot act (u = B⁺ρ drops them): give them as 0, or ask "
                             "for the error dynamics with error_poles or error_bandwidth")
    return gain


def place_error_poles(reference: LinearReference, basis: Matrix,
                      poles: Sequence[Sequence[float]], finite_difference: bool,
                      channels: Sequence[str]) -> Matrix:
    """The K, (nx, nx), inside range(B), whose closed-loop error dynamics (see the module
    docstring) have the requested real discrete poles, `poles[j]` for channel j (as many
    as the channel has error states, each in (−1, 1)).

    Raises `ParameterError` on ``error_poles`` when the poles are not that, the channels
    are coupled, or a channel's error dynamics cannot be placed (uncontrollable, or a pole
    repeated more often than the channel has inputs).
    """
    F, C, T = reference.F, reference.C, reference.period
    nx = F.shape[0]
    P = basis @ basis.T
    groups = _channel_states(F, P, C, channels)
    if len(poles) != len(groups):
        raise ParameterError("error_poles", f"needs the poles of {len(groups)} channels "
                             f"({', '.join(channels)}), got {len(poles)}")
    # the closed loop is Φ + Ψ L and K = Σ L, channel by channel
    Phi, Psi, Sigma = (_finite_difference_loop(F, P, T, channels) if finite_difference
                       else (F, P, P))
    K = np.zeros((nx, nx))
    for name, states, wanted in zip(channels, groups, poles, strict=True):
        wanted = [float(p) for p in wanted]
        if len(wanted) != len(states):
            raise ParameterError("error_poles", f"channel {name} has {len(states)} error "
                                 f"states: give {len(states)} poles, got {len(wanted)}")
        if any(not abs(p) < 1.0 for p in wanted):
            raise ParameterError("error_poles", f"channel {name}: poles must lie in (−1, 1) "
                                 f"(a stable error), got {wanted}")
        idx = np.array(states)
        if finite_difference:
            inputs = np.flatnonzero(np.abs(Psi[idx]).max(axis=0) > _TOLERANCE)
            Psi_j, Sigma_j = Psi[np.ix_(idx, inputs)], Sigma[np.ix_(idx, inputs)]
        else:  # an orthonormal basis of the channel's part of range(B)
            values, vectors = np.linalg.eigh(P[np.ix_(idx, idx)])
            Psi_j = Sigma_j = np.where(np.abs(vectors) > _TOLERANCE, vectors, 0.0)[
                :, values > 0.5]
        L = _place(Phi[np.ix_(idx, idx)], Psi_j, wanted, name)
        K[np.ix_(idx, idx)] = Sigma_j @ L
    return K


def _channel_states(F: Matrix, P: Matrix, C: Matrix, channels: Sequence[str]
                    ) -> list[list[int]]:
    """The state indices of each channel: the connected parts of the coupling by F and by
    range(B), each holding one tracked output; refused if the channels are coupled."""
    nx = F.shape[0]
    coupled = (np.abs(F) + np.abs(P) + np.abs(F.T) + np.abs(P.T)) > _TOLERANCE
    part = -np.ones(nx, dtype=int)
    for start in range(nx):
        if part[start] >= 0:
            continue
        part[start], stack = start, [start]
        while stack:
            i = stack.pop()
            for neighbour in np.flatnonzero(coupled[i]):
                if part[neighbour] < 0:
                    part[neighbour] = start
                    stack.append(int(neighbour))
    groups = []
    for j, name in enumerate(channels):
        tracked = np.flatnonzero(np.abs(C[j]) > _TOLERANCE)
        if len(tracked) != 1:
            raise ParameterError("error_poles", f"channel {name} is not one state of the "
                                 "reference model: give controller.gain instead")
        members = np.flatnonzero(part == part[tracked[0]])
        outputs = np.flatnonzero(np.abs(C[:, members]).max(axis=1) > _TOLERANCE)
        if len(outputs) != 1:
            raise ParameterError("error_poles", "the reference or range(B) couples the "
                                 f"channels {', '.join(channels[int(k)] for k in outputs)}: "
                                 "give controller.gain instead")
        groups.append(sorted(int(i) for i in members))
    return groups


def _finite_difference_loop(F: Matrix, P: Matrix, T: float, channels: Sequence[str]
                            ) -> tuple[Matrix, Matrix, Matrix]:
    """(Φ, Ψ, Σ) of x = (q, v), v the first difference: e_v(k+1) = (F_v + L) e(k),
    e_q(k+1) = e_q(k) + T e_v(k+1), L (m, nx) free, K = Σ L = [0; L]."""
    nx = F.shape[0]
    m = nx // 2
    velocity = np.zeros(nx)
    velocity[m:] = 1.0
    if nx != 2 * m or not np.allclose(P, np.diag(velocity), atol=1e-9):
        raise ParameterError("error_poles", "with velocities from differences the input "
                             "must reach exactly the velocity rows (range(B) = rows "
                             f"{m + 1}…{nx}), for channels {', '.join(channels)}")
    E = np.zeros((nx, nx))
    E[:m, :m] = np.eye(m)
    H = np.vstack([T * np.eye(m), np.eye(m)])
    return E + H @ F[m:], H, np.vstack([np.zeros((m, m)), np.eye(m)])


def _place(Phi: Matrix, Psi: Matrix, poles: list[float], name: str) -> Matrix:
    """L, (r, n), with the characteristic polynomial of Φ + Ψ L equal to Π (z − p_i)."""
    n, r = Psi.shape
    controllability = np.hstack([np.linalg.matrix_power(Phi, i) @ Psi for i in range(n)])
    if r == 0 or np.linalg.matrix_rank(controllability, tol=1e-9) < n:
        raise ParameterError("error_poles", f"channel {name}: the input cannot move every "
                             "error state (not controllable): its poles cannot be placed")
    if r == 1:  # Ackermann: L = −e_nᵀ 𝒞⁻¹ φ(Φ), any multiplicity
        phi = np.zeros((n, n))
        for c in np.poly(poles):
            phi = phi @ Phi + c * np.eye(n)
        L = -np.linalg.solve(controllability, phi)[-1:]
    else:
        from scipy.signal import place_poles  # only for a channel with several inputs
        try:
            L = -place_poles(Phi, Psi, poles).gain_matrix
        except ValueError as exc:
            raise ParameterError("error_poles", f"channel {name}: {exc}") from None
    achieved = np.poly(Phi + Psi @ L)
    if not np.allclose(achieved, np.poly(poles), rtol=0.0, atol=1e-8):
        raise ParameterError("error_poles", f"channel {name}: the poles {poles} could not be "
                             "placed accurately")
    return np.asarray(L, dtype=np.float64)
