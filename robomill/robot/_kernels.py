"""numba kernels of the robot model: forward kinematics, elastic Jacobian, compliance and
deflection for many poses in one call.

Private: the public wrappers in ``robomill/robot/model.py`` (``RobotModel.*_batch``) validate and
prepare the inputs; these kernels assume contiguous float64 arrays of the right shapes and
only compute. Each is checked against Pinocchio and a slow NumPy twin in tests/test_robot.py.

Arrays (from ``RobotDescription.kernel_arrays``):
    alpha (8,) rad; xyz (8, 3) mm; qidx (8,) axis index 0..5 or -1 (virtual frame);
    qsign (8,) theta = qsign * q[qidx]; tcp (3,) TCP offset in the flange frame (mm);
    stiffness (24,) N*mm/rad, frame by frame, about x, y, z.
Frame i relative to i-1: RotX(alpha_i) @ Trans(xyz_i) @ RotZ(theta_i).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_NF = 8


@njit(cache=True)
def _chain(q, alpha, xyz, qidx, qsign, tcp, R, p):
    """World rotation R[i] (3x3) and origin p[i] of frame i+1 (i = 0..7, after RotZ(theta))
    and of the TCP (i = 8), written into R (9, 3, 3) and p (9, 3)."""
    cos_a = np.empty(_NF)
    sin_a = np.empty(_NF)
    _alpha_cos_sin(alpha, cos_a, sin_a)
    _chain_cs(q, cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, _NF)


@njit(cache=True)
def _alpha_cos_sin(alpha, cos_a, sin_a):
    """cos and sin of the frames' alpha (the constant part of :func:`_chain`), for callers
    that evaluate many poses of one robot (:func:`_chain_cs`)."""
    for i in range(_NF):
        cos_a[i] = math.cos(alpha[i])
        sin_a[i] = math.sin(alpha[i])


@njit(cache=True)
def _chain_cs(q, cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, n_frames):
    """:func:`_chain` with cos and sin of alpha given (:func:`_alpha_cos_sin`; the same
    numbers, so the same results bit for bit), of the first ``n_frames`` frames only: with
    ``n_frames`` < 8 the later frames and the TCP are not written."""
    r00 = 1.0; r01 = 0.0; r02 = 0.0
    r10 = 0.0; r11 = 1.0; r12 = 0.0
    r20 = 0.0; r21 = 0.0; r22 = 1.0
    px = 0.0; py = 0.0; pz = 0.0
    for i in range(n_frames):
        ca = cos_a[i]; sa = sin_a[i]
        # B = R @ RotX(alpha): columns x, y*ca + z*sa, -y*sa + z*ca
        b00 = r00; b01 = r01 * ca + r02 * sa; b02 = -r01 * sa + r02 * ca
        b10 = r10; b11 = r11 * ca + r12 * sa; b12 = -r11 * sa + r12 * ca
        b20 = r20; b21 = r21 * ca + r22 * sa; b22 = -r21 * sa + r22 * ca
        x = xyz[i, 0]; y = xyz[i, 1]; z = xyz[i, 2]
        px += b00 * x + b01 * y + b02 * z
        py += b10 * x + b11 * y + b12 * z
        pz += b20 * x + b21 * y + b22 * z
        th = 0.0
        if qidx[i] >= 0:
            th = qsign[i] * q[qidx[i]]
        if th == 0.0:  # a virtual frame or a zero angle: cos(+-0) = 1, sin(+-0) = +-0 exactly
            ct = 1.0; st = th
        else:
            ct = math.cos(th); st = math.sin(th)
        # R = B @ RotZ(theta): columns x*ct + y*st, -x*st + y*ct, z
        r00 = b00 * ct + b01 * st; r01 = -b00 * st + b01 * ct; r02 = b02
        r10 = b10 * ct + b11 * st; r11 = -b10 * st + b11 * ct; r12 = b12
        r20 = b20 * ct + b21 * st; r21 = -b20 * st + b21 * ct; r22 = b22
        R[i, 0, 0] = r00; R[i, 0, 1] = r01; R[i, 0, 2] = r02
        R[i, 1, 0] = r10; R[i, 1, 1] = r11; R[i, 1, 2] = r12
        R[i, 2, 0] = r20; R[i, 2, 1] = r21; R[i, 2, 2] = r22
        p[i, 0] = px; p[i, 1] = py; p[i, 2] = pz
    if n_frames < _NF:
        return
    tx = tcp[0]; ty = tcp[1]; tz = tcp[2]
    for a in range(3):
        for b in range(3):
            R[_NF, a, b] = R[_NF - 1, a, b]
    p[_NF, 0] = px + r00 * tx + r01 * ty + r02 * tz
    p[_NF, 1] = py + r10 * tx + r11 * ty + r12 * tz
    p[_NF, 2] = pz + r20 * tx + r21 * ty + r22 * tz


@njit(cache=True)
def _elastic_columns(R, p, J):
    """J (6, 24): column 3i+k is the TCP twist (world axes at the TCP) for a unit rotation
    about axis k of frame i+1: [a x (p_tcp - p_i); a]."""
    tx = p[_NF, 0]; ty = p[_NF, 1]; tz = p[_NF, 2]
    for i in range(_NF):
        dx = tx - p[i, 0]; dy = ty - p[i, 1]; dz = tz - p[i, 2]
        for k in range(3):
            ax = R[i, 0, k]; ay = R[i, 1, k]; az = R[i, 2, k]
            c = 3 * i + k
            J[0, c] = ay * dz - az * dy
            J[1, c] = az * dx - ax * dz
            J[2, c] = ax * dy - ay * dx
            J[3, c] = ax
            J[4, c] = ay
            J[5, c] = az


@njit(cache=True)
def batch_fk(q, alpha, xyz, qidx, qsign, tcp, out):
    """out[n] = world_T_tool (4x4) at q[n]."""
    R = np.empty((_NF + 1, 3, 3))
    p = np.empty((_NF + 1, 3))
    cos_a = np.empty(_NF)
    sin_a = np.empty(_NF)
    _alpha_cos_sin(alpha, cos_a, sin_a)
    for n in range(q.shape[0]):
        _chain_cs(q[n], cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, _NF)
        for a in range(3):
            for b in range(3):
                out[n, a, b] = R[_NF, a, b]
            out[n, a, 3] = p[_NF, a]
            out[n, 3, a] = 0.0
        out[n, 3, 3] = 1.0


@njit(cache=True)
def batch_elastic_jacobian(q, alpha, xyz, qidx, qsign, tcp, out):
    """out[n] = J_e (6x24) at q[n]."""
    R = np.empty((_NF + 1, 3, 3))
    p = np.empty((_NF + 1, 3))
    cos_a = np.empty(_NF)
    sin_a = np.empty(_NF)
    _alpha_cos_sin(alpha, cos_a, sin_a)
    for n in range(q.shape[0]):
        _chain_cs(q[n], cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, _NF)
        _elastic_columns(R, p, out[n])


@njit(cache=True)
def _compliance_one(J, stiffness, C):
    for a in range(6):
        for b in range(a, 6):
            s = 0.0
            for c in range(3 * _NF):
                s += J[a, c] * J[b, c] / stiffness[c]
            C[a, b] = s
            C[b, a] = s


@njit(cache=True)
def batch_compliance(q, alpha, xyz, qidx, qsign, tcp, stiffness, out):
    """out[n] = J_e K^-1 J_e^T (6x6) at q[n]."""
    R = np.empty((_NF + 1, 3, 3))
    p = np.empty((_NF + 1, 3))
    cos_a = np.empty(_NF)
    sin_a = np.empty(_NF)
    _alpha_cos_sin(alpha, cos_a, sin_a)
    J = np.empty((6, 3 * _NF))
    for n in range(q.shape[0]):
        _chain_cs(q[n], cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, _NF)
        _elastic_columns(R, p, J)
        _compliance_one(J, stiffness, out[n])


@njit(cache=True)
def batch_deflection(q, alpha, xyz, qidx, qsign, tcp, stiffness, wrench, out):
    """out[n] = C(q[n]) @ wrench[n], as J_e (K^-1 (J_e^T w)) without forming C."""
    R = np.empty((_NF + 1, 3, 3))
    p = np.empty((_NF + 1, 3))
    cos_a = np.empty(_NF)
    sin_a = np.empty(_NF)
    _alpha_cos_sin(alpha, cos_a, sin_a)
    J = np.empty((6, 3 * _NF))
    for n in range(q.shape[0]):
        _chain_cs(q[n], cos_a, sin_a, xyz, qidx, qsign, tcp, R, p, _NF)
        _elastic_columns(R, p, J)
        for a in range(6):
            out[n, a] = 0.0
        for c in range(3 * _NF):
            t = 0.0
            for a in range(6):
                t += J[a, c] * wrench[n, a]
            t /= stiffness[c]
            for a in range(6):
                out[n, a] += J[a, c] * t


@njit(cache=True)
def modal_receptance(P, inv_den, out):
    """out[n, i, j] = sum over modes r of P[i, r] P[j, r] inv_den[n, r]: the receptance
    of modes with participations P (m, R) and 1 / (w_r^2 - w^2 + 2 i zeta w_r w) (F, R),
    summed over r in order with the product taken as (P P) inv, as
    ``numpy.einsum("ir,jr,nr->nij", P, P, inv_den)`` does, so the same numbers bit for
    bit (tests/test_robot_dynamics.py), without einsum's generic loop."""
    F, R = inv_den.shape
    m = P.shape[0]
    for f in range(F):
        for i in range(m):
            for j in range(m):
                acc = 0j
                for r in range(R):
                    acc += (P[i, r] * P[j, r]) * inv_den[f, r]
                out[f, i, j] = acc
