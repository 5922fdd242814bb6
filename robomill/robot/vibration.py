"""Vibration of the elastic coordinates around a pose: M_e ë + D ė + K_θ e = J_eᵀ w(t).

The 24 elastic rotations e (rad) of the bushings, their mass matrix M_e (t·mm², from the
robot's CRBA at the pose), the diagonal stiffness K_θ (N·mm/rad, Table 2) and modal
damping D (a ratio ``zeta`` per mode) are decoupled by the mass-normalised modes phi
(phiᵀ M_e phi = I, phiᵀ K_θ phi = diag(omega²)). Each mode

    η̈ + 2 ζ ω η̇ + ω² η = b·w,        b = phiᵀ J_eᵀ (one row per mode)

is advanced *exactly* over a step h for a wrench w held constant over the step (zero-order
hold), with the 2×2 transition matrix and input vector from the matrix exponential: no
stability limit on the step, no numerical damping. The TCP twist displacement
(6: mm, rad; world axes at the TCP) is J_e e = bᵀ η.

Units: t, mm, s, N (1 N = 1 t·mm/s²), N·mm; omega in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit


@dataclass(frozen=True)
class ModalModel:
    omega_rad_s: np.ndarray  # (m,)
    zeta: np.ndarray         # (m,)
    b: np.ndarray            # (m, 6): modal force per unit wrench; TCP twist = b.T @ eta
    phi: np.ndarray          # (n, m) mass-normalised mode shapes

    @property
    def frequency_hz(self) -> np.ndarray:
        return self.omega_rad_s / (2 * np.pi)

    def static_compliance(self) -> np.ndarray:
        """Σ b_i b_iᵀ / ω_i² (6×6) = J_e K⁻¹ J_eᵀ when all modes are kept."""
        return (self.b.T / self.omega_rad_s ** 2) @ self.b

    def frf(self, freq_hz: np.ndarray) -> np.ndarray:
        """Receptance (F, 6, 6): TCP twist per unit wrench at each frequency."""
        w = 2 * np.pi * np.asarray(freq_hz, dtype=np.float64)[:, None]
        den = self.omega_rad_s ** 2 - w ** 2 + 2j * self.zeta * self.omega_rad_s * w  # (F, m)
        return np.einsum("mi,fm,mj->fij", self.b, 1.0 / den, self.b)


def modal_model(M: np.ndarray, K: np.ndarray, J_e: np.ndarray,
                zeta: float | np.ndarray = 0.05) -> ModalModel:
    """Modes of (M, K) (n×n, K diagonal or full, both symmetric positive definite) and their
    coupling to the TCP through J_e (6×n)."""
    M = np.asarray(M, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if K.ndim == 1:
        K = np.diag(K)
    w2, phi = scipy.linalg.eigh(K, M)  # phi.T M phi = I
    if np.any(w2 <= 0):
        raise ValueError("stiffness or mass matrix is not positive definite")
    omega = np.sqrt(w2)
    z = np.broadcast_to(np.asarray(zeta, dtype=np.float64), omega.shape).copy()
    if np.any((z <= 0) | (z >= 1)):
        raise ValueError("modal damping ratios must be in (0, 1)")
    b = phi.T @ np.asarray(J_e, dtype=np.float64).T  # (m, 6)
    return ModalModel(omega, z, b, phi)


def discretise(model: ModalModel, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold transition of each mode over the step h (s):
    [η, η̇]_{k+1} = A_i [η, η̇]_k + g_i u_k, u = b_i·w. Returns A (m, 2, 2), g (m, 2)."""
    m = len(model.omega_rad_s)
    A = np.empty((m, 2, 2))
    g = np.empty((m, 2))
    for i, (w, z) in enumerate(zip(model.omega_rad_s, model.zeta)):
        F = np.array([[0.0, 1.0, 0.0], [-w * w, -2 * z * w, 1.0], [0.0, 0.0, 0.0]])
        E = scipy.linalg.expm(F * h)
        A[i] = E[:2, :2]
        g[i] = E[:2, 2]
    return A, g


@njit(cache=True)
def modal_step(A, g, b, eta, deta, wrench, twist_out, twist_vel_out):
    """Advance every mode one step under ``wrench`` (6) held over the step; write the TCP
    twist displacement and velocity (6 each) after the step. No allocation."""
    m = eta.shape[0]
    for k in range(6):
        twist_out[k] = 0.0
        twist_vel_out[k] = 0.0
    for i in range(m):
        u = 0.0
        for k in range(6):
            u += b[i, k] * wrench[k]
        e0 = eta[i]
        d0 = deta[i]
        e1 = A[i, 0, 0] * e0 + A[i, 0, 1] * d0 + g[i, 0] * u
        d1 = A[i, 1, 0] * e0 + A[i, 1, 1] * d0 + g[i, 1] * u
        eta[i] = e1
        deta[i] = d1
        for k in range(6):
            twist_out[k] += b[i, k] * e1
            twist_vel_out[k] += b[i, k] * d1


@njit(cache=True)
def modal_response(A, g, b, wrenches, eta, deta, twist, twist_vel):
    """Response to a wrench history (T, 6), from the modal state (eta, deta), into
    twist (T, 6) and twist_vel (T, 6): row t is the state after step t."""
    tw = np.empty(6)
    tv = np.empty(6)
    for t in range(wrenches.shape[0]):
        modal_step(A, g, b, eta, deta, wrenches[t], tw, tv)
        for k in range(6):
            twist[t, k] = tw[k]
            twist_vel[t, k] = tv[k]
