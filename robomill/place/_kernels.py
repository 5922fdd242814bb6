"""numba kernels of the placement stage: batch analytic inverse kinematics for one chosen
KUKA status, the TCP pose from a tool axis and a spin, and the per-pose evaluation of a
placement (reachability, joint limits, singularities, axis continuity, capsule/box
clearance and the translational TCP deflection); ``evaluate_placement`` wraps the last with
the stock's workspace and overlap checks and the reductions, so that one annealing step is
one call (issue 15: the Python around the kernel cost half as much as the kernel).

Private: ``robomill/place/placement.py`` validates and prepares the arrays; these kernels assume
contiguous float64/int64 arrays of the right shapes and only compute. Each is tested
against its slow twin (``robomill.robot.ik.solve_ik``, ``robomill.robot.ik.tool_pose``,
``RobotModel.frame_poses``, ``RobotModel.deflection``) in tests/test_place_kernels.py.

The inverse kinematics is the method of ``robomill/robot/ik.py`` without its Newton refinement
(the analytic solution is exact for the description's geometry, which ``ik._geometry``
checks): wrist centre from the TCP pose; A1 from its azimuth (status bit 0: basic area or
overhead); A2, A3 from the planar two-link problem with the arm offset (the elbow branch
whose A3 gives status bit 1); A4, A5, A6 from the Z-Y-Z decomposition of the remaining
rotation (the wrist branch whose A5 gives status bit 2). Each axis is then taken as the
copy (+- 360 deg) nearest to the previous pose's value, or, for the first pose, the copy
inside the limits farthest from them, so the configuration is continuous along a path.

Packed IK geometry ``geo`` (see ``placement.ik_geometry_array``):
    0 z1, 1..6 theta signs s[0..5], 7..15 R12 (row-major), 16..18 t12, 19..20 l2,
    21..22 w4, 23 wrist_sign, 24 d8, 25 theta3_stretched, 26 alpha of frame 6,
    27 elbow phi (A3 at the stretched arm, rad).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robomill.cell import _point_box_dist
from robomill.robot import _alpha_cos_sin, _chain_cs, _elastic_columns

TWO_PI = 2.0 * math.pi

# violation codes (bit mask per pose)
CODE_UNREACHABLE = 1
CODE_LIMIT = 2
CODE_WRIST = 4
CODE_ELBOW = 8
CODE_SHOULDER = 16
CODE_COLLISION = 32
CODE_JUMP = 64


@njit(cache=True)
def _wrap(a):
    r = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    # r in [-pi, pi); KUKA/ik.py use (-pi, pi]
    if r <= -math.pi:
        r += TWO_PI
    return r


@njit(cache=True)
def _dist_to_multiple(x, m):
    """|math.remainder(x, m)|: distance of x to the nearest multiple of m."""
    return abs(x - m * math.floor(x / m + 0.5))


@njit(cache=True)
def _status_bit2(a5):
    """1 unless 0 <= A5 < 180 deg or A5 < -180 deg (ik._status_bits)."""
    if (0.0 <= a5 < math.pi) or a5 < -math.pi:
        return 0
    return 1


@njit(cache=True)
def segment_box_distance(a, b, h):
    """Exact distance from the segment a-b to the box [-h, h] (box frame), mm.

    Along ``p(t) = a + t (b - a)`` each coordinate's excess over the box is 0 inside the
    slab and linear outside, so the squared distance is a quadratic on each interval
    between the (at most 6) parameters where a coordinate crosses a face; the minimum is
    that of the interval minima, each in closed form. (``robomill.cell.collision`` searches the
    same convex function by golden sections; tests compare the two.)"""
    return _segment_box_distance(a, b, h, np.empty(8))


@njit(cache=True)
def _segment_box_distance(a, b, h, ts):
    """:func:`segment_box_distance` with its scratch ``ts`` (8,) given (no allocation in
    the evaluation's inner loop)."""
    d0 = b[0] - a[0]
    d1 = b[1] - a[1]
    d2 = b[2] - a[2]
    m = 0
    ts[m] = 0.0
    m += 1
    ts[m] = 1.0
    m += 1
    for i in range(3):
        di = b[i] - a[i]
        if di != 0.0:
            for sgn in (-1.0, 1.0):
                t = (sgn * h[i] - a[i]) / di
                if 0.0 < t < 1.0:
                    ts[m] = t
                    m += 1
    # insertion sort of ts[:m]
    for i in range(1, m):
        x = ts[i]
        j = i - 1
        while j >= 0 and ts[j] > x:
            ts[j + 1] = ts[j]
            j -= 1
        ts[j + 1] = x
    best = 1e300
    for k in range(m - 1):
        t0 = ts[k]
        t1 = ts[k + 1]
        tm = 0.5 * (t0 + t1)
        A = 0.0
        B = 0.0
        C = 0.0
        for i in range(3):
            di = d0 if i == 0 else (d1 if i == 1 else d2)
            pm = a[i] + tm * di
            if pm > h[i]:
                c0 = a[i] - h[i]
            elif pm < -h[i]:
                c0 = a[i] + h[i]
            else:
                continue
            # (c0 + t di)^2
            A += di * di
            B += 2.0 * c0 * di
            C += c0 * c0
        if A > 0.0:
            t = -B / (2.0 * A)
            t = min(t1, max(t0, t))
        else:
            t = t0
        v = (A * t + B) * t + C
        if v < best:
            best = v
    return math.sqrt(max(best, 0.0))


@njit(cache=True)
def tool_frame(pos, axis, spin, ref, R, p):
    """``robomill.robot.ik.tool_pose``: R (3x3) with x = -axis, z = the first of the reference
    directions ``ref[0], ref[1], ref[2]`` (tool_pose's reference, then +Z, +Y, all given in
    the frame of pos and axis) not parallel to x, made orthogonal to x, then y and z turned
    by ``spin`` about x; p = pos."""
    _tool_frame_cs(pos, axis, math.cos(spin), math.sin(spin), ref, R, p)


@njit(cache=True)
def _tool_frame_cs(pos, axis, c, s, ref, R, p):
    """:func:`tool_frame` with c = cos(spin), s = sin(spin) given (once per evaluation of
    a placement: the spin is the placement's)."""
    n = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    x0 = -axis[0] / n
    x1 = -axis[1] / n
    x2 = -axis[2] / n
    z0 = 0.0
    z1 = 0.0
    z2 = 0.0
    found = False
    for k in range(3):
        r0 = ref[k, 0]
        r1 = ref[k, 1]
        r2 = ref[k, 2]
        d = r0 * x0 + r1 * x1 + r2 * x2
        z0 = r0 - d * x0
        z1 = r1 - d * x1
        z2 = r2 - d * x2
        nz = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
        nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if nz > 1e-6 * max(1.0, nr):
            z0 /= nz
            z1 /= nz
            z2 /= nz
            found = True
            break
    if not found:
        z0 = 0.0
        z1 = 0.0
        z2 = 1.0
    # y0 = z x x
    y0 = z1 * x2 - z2 * x1
    y1 = z2 * x0 - z0 * x2
    y2 = z0 * x1 - z1 * x0
    R[0, 0] = x0
    R[1, 0] = x1
    R[2, 0] = x2
    R[0, 1] = c * y0 + s * z0
    R[1, 1] = c * y1 + s * z1
    R[2, 1] = c * y2 + s * z2
    R[0, 2] = -s * y0 + c * z0
    R[1, 2] = -s * y1 + c * z1
    R[2, 2] = -s * y2 + c * z2
    p[0] = pos[0]
    p[1] = pos[1]
    p[2] = pos[2]


@njit(cache=True)
def ik_analytic(Rt, pt, geo, ikc, cos_a, sin_a, xyz, qidx, qsign, tcp, ax_sign, ax_off,
                status, Rw, pw, axes, q, N):
    """One configuration of the TCP pose (Rt, pt) (base frame) with the given status.
    Writes KUKA axes (rad, each in (-pi, pi]) into ``axes``; returns (ok, reach_deficit_mm)
    where ok is False when the wrist centre is out of the arm's reach (deficit > 0 then).
    ``cos_a``, ``sin_a``: the frames' alpha (``robomill.robot._alpha_cos_sin``); ``q`` (6,)
    and ``N`` (3, 3) are scratch; Rw, pw hold frames 1..5 afterwards (the rest is not
    written). ``ikc``: :func:`_ik_constants` of ``geo``."""
    z1 = geo[0]
    # flange and wrist centre
    fx = pt[0] - (Rt[0, 0] * tcp[0] + Rt[0, 1] * tcp[1] + Rt[0, 2] * tcp[2])
    fy = pt[1] - (Rt[1, 0] * tcp[0] + Rt[1, 1] * tcp[1] + Rt[1, 2] * tcp[2])
    fz = pt[2] - (Rt[2, 0] * tcp[0] + Rt[2, 1] * tcp[1] + Rt[2, 2] * tcp[2])
    d8 = geo[24]
    X = fx - d8 * Rt[0, 2]
    Y = fy - d8 * Rt[1, 2]
    Z = fz - d8 * Rt[2, 2] - z1
    phi = math.atan2(Y, X)
    th1 = phi + (math.pi if (status & 1) else 0.0)
    c1 = math.cos(th1)
    s1 = math.sin(th1)
    w0 = c1 * X + s1 * Y - geo[16]
    w1 = -s1 * X + c1 * Y - geo[17]
    w2 = Z - geo[18]
    # u = R12^T w
    ux = geo[7] * w0 + geo[10] * w1 + geo[13] * w2
    uy = geo[8] * w0 + geo[11] * w1 + geo[14] * w2
    l20 = geo[19]
    l21 = geo[20]
    w40 = geo[21]
    w41 = geo[22]
    nl = ikc[0]
    nw = ikc[1]
    r2 = ux * ux + uy * uy
    cc = (r2 - nl * nl - nw * nw) / (2.0 * nl * nw)
    if cc > 1.0 + 1e-12:
        return False, math.sqrt(r2) - (nl + nw)
    if cc < -1.0 - 1e-12:
        return False, abs(nl - nw) - math.sqrt(r2)
    cc = min(1.0, max(-1.0, cc))
    acc = math.acos(cc)
    th3s = geo[25]
    s = geo[1:7]
    want1 = (status >> 1) & 1
    th3 = acc + th3s
    for elbow in (1.0, -1.0):
        th3 = elbow * acc + th3s
        a3 = _wrap((th3 / s[2] - ax_off[2]) * ax_sign[2])
        bit1 = 1 if a3 >= geo[27] else 0
        if bit1 == want1:
            break
    c3 = math.cos(th3)
    s3 = math.sin(th3)
    vx = l20 + c3 * w40 - s3 * w41
    vy = l21 + s3 * w40 + c3 * w41
    th2 = math.atan2(uy, ux) - math.atan2(vy, vx)
    for i in range(3, 6):
        q[i] = 0.0
    q[0] = th1 / s[0]
    q[1] = th2 / s[1]
    q[2] = th3 / s[2]
    _chain_cs(q, cos_a, sin_a, xyz, qidx, qsign, tcp, Rw, pw, 5)
    # R6pre = R5 @ RotX(alpha_6); N = R6pre^T Rt
    ca = ikc[2]
    sa = ikc[3]
    for j in range(3):
        # columns of R6pre: x = R5[:,0], y = R5[:,1] ca + R5[:,2] sa, z = -R5[:,1] sa + R5[:,2] ca
        e0 = Rw[4, 0, 0] * Rt[0, j] + Rw[4, 1, 0] * Rt[1, j] + Rw[4, 2, 0] * Rt[2, j]
        e1y = Rw[4, 0, 1] * Rt[0, j] + Rw[4, 1, 1] * Rt[1, j] + Rw[4, 2, 1] * Rt[2, j]
        e1z = Rw[4, 0, 2] * Rt[0, j] + Rw[4, 1, 2] * Rt[1, j] + Rw[4, 2, 2] * Rt[2, j]
        N[0, j] = e0
        N[1, j] = ca * e1y + sa * e1z
        N[2, j] = -sa * e1y + ca * e1z
    sb = math.sqrt(N[0, 2] ** 2 + N[1, 2] ** 2)
    b = math.atan2(sb, N[2, 2])
    if sb < 1e-12:
        a = 0.0
        if N[2, 2] > 0:
            b = 0.0
            c = math.atan2(N[1, 0], N[0, 0])
        else:
            b = math.pi
            c = math.atan2(N[1, 0], N[1, 1])
    else:
        a = math.atan2(N[1, 2], N[0, 2])
        c = math.atan2(N[2, 1], -N[2, 0])
    want2 = (status >> 2) & 1
    ws = geo[23]
    for flip in range(2):
        if flip == 0:
            aa, bb, cc2 = a, b, c
        else:
            aa, bb, cc2 = a + math.pi, -b, c + math.pi
        q[3] = aa / s[3]
        q[4] = bb / ws / s[4]
        q[5] = cc2 / s[5]
        a5 = _wrap((q[4] - ax_off[4]) * ax_sign[4])
        if _status_bit2(a5) == want2:
            break
    for i in range(6):
        axes[i] = _wrap((q[i] - ax_off[i]) * ax_sign[i])
        if abs(axes[i]) < 1e-12:
            axes[i] = 0.0
    return True, 0.0


@njit(cache=True)
def _ik_constants(geo, ikc):
    """The pose-independent numbers of :func:`ik_analytic` (once per batch): ikc (4,) =
    |l2|, |w4|, cos and sin of frame 6's alpha."""
    ikc[0] = math.sqrt(geo[19] * geo[19] + geo[20] * geo[20])
    ikc[1] = math.sqrt(geo[21] * geo[21] + geo[22] * geo[22])
    ikc[2] = math.cos(geo[26])
    ikc[3] = math.sin(geo[26])


@njit(cache=True)
def choose_copies(axes, prev, has_prev, lo, hi):
    """Each axis +- 2 pi k: nearest to ``prev`` (continuity), or for the first pose the
    copy inside [lo, hi] farthest from the limits (the value itself if none is inside)."""
    for i in range(6):
        a = axes[i]
        if has_prev:
            k = math.floor((prev[i] - a) / TWO_PI + 0.5)
            axes[i] = a + TWO_PI * k
        else:
            best = a
            best_m = -1e300
            k0 = math.ceil((lo[i] - a) / TWO_PI - 1e-12)
            k1 = math.floor((hi[i] - a) / TWO_PI + 1e-12)
            for k in range(int(k0), int(k1) + 1):
                v = a + TWO_PI * k
                m = min(v - lo[i], hi[i] - v)
                if m > best_m + 1e-12:
                    best_m = m
                    best = v
            axes[i] = best


@njit(cache=True)
def ik_batch(T, status, geo, alpha, xyz, qidx, qsign, tcp, ax_sign, ax_off, lo, hi,
             continuous, axes_out, ok_out):
    """Batch IK of world_T_tool poses T (n, 4, 4) for one status; ``continuous``: choose the
    copies along the sequence (else each pose alone, as its first pose)."""
    n = T.shape[0]
    Rw = np.empty((9, 3, 3))
    pw = np.empty((9, 3))
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    a = np.empty(6)
    prev = np.zeros(6)
    qs = np.empty(6)
    Ns = np.empty((3, 3))
    cos_a = np.empty(alpha.shape[0])
    sin_a = np.empty(alpha.shape[0])
    _alpha_cos_sin(alpha, cos_a, sin_a)
    ikc = np.empty(4)
    _ik_constants(geo, ikc)
    has_prev = False
    for i in range(n):
        for r in range(3):
            for c in range(3):
                Rt[r, c] = T[i, r, c]
            pt[r] = T[i, r, 3]
        ok, _ = ik_analytic(Rt, pt, geo, ikc, cos_a, sin_a, xyz, qidx, qsign, tcp, ax_sign,
                            ax_off, status, Rw, pw, a, qs, Ns)
        ok_out[i] = ok
        if not ok:
            for k in range(6):
                axes_out[i, k] = np.nan
            continue
        choose_copies(a, prev, has_prev and continuous, lo, hi)
        for k in range(6):
            axes_out[i, k] = a[k]
            prev[k] = a[k]
        has_prev = True


@njit(cache=True)
def stock_overlap(stock_c, stock_h, R, fixed_c, fixed_h):
    """Largest penetration depth of the stock boxes (centres stock_c (S, 3), half extents,
    all turned by R = RotZ(gamma) in world axes) into the axis-aligned fixed boxes
    (centres, half extents, world): separating axes X0, Y0, the stock's x, y (all
    horizontal) and Z0. Returns (depth, index of the fixed box) or (0, -1)."""
    worst = 0.0
    which = -1
    for i in range(stock_c.shape[0]):
        for j in range(fixed_c.shape[0]):
            depth = stock_h[i, 2] + fixed_h[j, 2] - abs(stock_c[i, 2] - fixed_c[j, 2])
            for k in range(4):
                if k == 0:
                    ax0, ax1 = 1.0, 0.0
                elif k == 1:
                    ax0, ax1 = 0.0, 1.0
                elif k == 2:
                    ax0, ax1 = R[0, 0], R[1, 0]
                else:
                    ax0, ax1 = R[0, 1], R[1, 1]
                ra = (stock_h[i, 0] * abs(ax0 * R[0, 0] + ax1 * R[1, 0])
                      + stock_h[i, 1] * abs(ax0 * R[0, 1] + ax1 * R[1, 1]))
                rb = fixed_h[j, 0] * abs(ax0) + fixed_h[j, 1] * abs(ax1)
                sep = abs(ax0 * (stock_c[i, 0] - fixed_c[j, 0])
                          + ax1 * (stock_c[i, 1] - fixed_c[j, 1]))
                depth = min(depth, ra + rb - sep)
            if depth > worst:
                worst = depth
                which = j
    return worst, which


@njit(cache=True)
def frame_origins_batch(q, alpha, xyz, qidx, qsign, tcp, R_out, p_out):
    """world rotation and origin of frames 1..8 and the TCP at model angles q (n, 6):
    R_out (n, 9, 3, 3), p_out (n, 9, 3) (``RobotModel.frame_poses``)."""
    cos_a = np.empty(alpha.shape[0])
    sin_a = np.empty(alpha.shape[0])
    _alpha_cos_sin(alpha, cos_a, sin_a)
    for i in range(q.shape[0]):
        _chain_cs(q[i], cos_a, sin_a, xyz, qidx, qsign, tcp, R_out[i], p_out[i],
                  alpha.shape[0])


@njit(cache=True)
def evaluate_poses(pos_wp, axis_wp, wrench_wp, cut, max_step, base_T_wp, ref, spin, status,
                   geo, alpha, xyz, qidx, qsign, tcp, stiffness, ax_sign, ax_off, lo, hi,
                   limit_margin, wrist_margin, elbow_margin, shoulder_margin_mm,
                   cap_frame, cap_local, cap_radius, cap_group,
                   box_center, box_R, box_half, box_group, group_clearance, group_mask,
                   exact_clearance, axes_out, code_out, viol_out, defl_out, clr_out, clr_cap, clr_box,
                   limit_out, wrist_out, elbow_out, shoulder_out):
    """Evaluate one placement on every pose of a path (workpiece frame inputs).

    pos_wp, axis_wp (n, 3); wrench_wp (n, 6) on the tool, workpiece axes (N, N*mm);
    cut (n,) int64 1 where the deflection counts; max_step (n,) largest axis change (rad)
    allowed from pose i-1 to i; base_T_wp (4, 4); ref (3, 3) reference directions of the
    spin in the base frame (tool_pose's reference, then +Z, +Y).
    Capsule k: from frame cap_frame[k, 0] point cap_local[k, 0] to frame cap_frame[k, 1]
    point cap_local[k, 1] (frame 0 = base, 1..8 = frames of Table 1, 9 = TCP), radius;
    its group g = cap_group[k] needs clearance group_clearance[g] to the boxes of box
    groups h with group_mask[g, h] != 0. Boxes in the base frame. With
    ``exact_clearance`` 0 a capsule/box pair that is certainly clear (its midpoint bound)
    is skipped, so clr_out is then only the smallest of the pairs computed (+inf if none);
    with 1 it is the exact smallest clearance of the pose.

    Per-pose outputs: axes (rad), violation code (bit mask), graded violation (degrees of
    margin deficit, mm/10 of reach or clearance deficit, +10 per unreachable pose), |dp|
    (mm, 0 where not cut), smallest clearance minus the required one (mm) and its capsule
    and box, smallest joint-limit margin (rad), wrist, elbow distances (rad), shoulder (mm).
    """
    n = pos_wp.shape[0]
    K = cap_frame.shape[0]
    B = box_center.shape[0]
    Rw = np.empty((9, 3, 3))
    pw = np.empty((9, 3))
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    pb = np.empty(3)
    kb = np.empty(3)
    a = np.empty(6)
    prev = np.zeros(6)
    q = np.empty(6)
    J = np.empty((6, 24))
    seg = np.empty((K, 2, 3))
    la = np.empty(3)
    lb = np.empty(3)
    wb = np.empty(6)
    qs = np.empty(6)
    Ns = np.empty((3, 3))
    ts8 = np.empty(8)
    cos_a = np.empty(alpha.shape[0])
    sin_a = np.empty(alpha.shape[0])
    _alpha_cos_sin(alpha, cos_a, sin_a)
    ikc = np.empty(4)
    _ik_constants(geo, ikc)
    # radius of the ball about each box's centre that holds the box (the broad phase)
    box_r = np.empty(B)
    for j in range(B):
        box_r[j] = math.sqrt(box_half[j, 0] ** 2 + box_half[j, 1] ** 2 + box_half[j, 2] ** 2)
    deg = 180.0 / math.pi
    c_spin = math.cos(spin)
    s_spin = math.sin(spin)
    has_prev = False
    for i in range(n):
        code = 0
        viol = 0.0
        for r in range(3):
            pb[r] = (base_T_wp[r, 0] * pos_wp[i, 0] + base_T_wp[r, 1] * pos_wp[i, 1]
                     + base_T_wp[r, 2] * pos_wp[i, 2] + base_T_wp[r, 3])
            kb[r] = (base_T_wp[r, 0] * axis_wp[i, 0] + base_T_wp[r, 1] * axis_wp[i, 1]
                     + base_T_wp[r, 2] * axis_wp[i, 2])
        _tool_frame_cs(pb, kb, c_spin, s_spin, ref, Rt, pt)
        ok, deficit = ik_analytic(Rt, pt, geo, ikc, cos_a, sin_a, xyz, qidx, qsign, tcp, ax_sign,
                                  ax_off, status, Rw, pw, a, qs, Ns)
        defl_out[i] = 0.0
        clr_out[i] = np.inf
        clr_cap[i] = -1
        clr_box[i] = -1
        if not ok:
            for k in range(6):
                axes_out[i, k] = np.nan
            code_out[i] = CODE_UNREACHABLE
            viol_out[i] = 10.0 + max(deficit, 0.0) / 10.0
            limit_out[i] = np.nan
            wrist_out[i] = np.nan
            elbow_out[i] = np.nan
            shoulder_out[i] = np.nan
            continue
        choose_copies(a, prev, has_prev, lo, hi)
        # joint limits and continuity
        mmin = 1e300
        jump = 0.0
        for k in range(6):
            m = min(a[k] - lo[k], hi[k] - a[k])
            mmin = min(mmin, m)
            if m < limit_margin:
                viol += (limit_margin - m) * deg
                code |= CODE_LIMIT
            if has_prev:
                jump = max(jump, abs(a[k] - prev[k]))
            axes_out[i, k] = a[k]
            prev[k] = a[k]
            q[k] = a[k] * ax_sign[k] + ax_off[k]
        limit_out[i] = mmin
        if has_prev and jump > max_step[i]:
            viol += (jump - max_step[i]) * deg
            code |= CODE_JUMP
        has_prev = True
        # singularities (ik.py's measures)
        s = geo[1:7]
        wr = _dist_to_multiple(s[4] * q[4], math.pi)
        el = _dist_to_multiple(s[2] * q[2] - geo[25], math.pi)
        _chain_cs(q, cos_a, sin_a, xyz, qidx, qsign, tcp, Rw, pw, alpha.shape[0])
        sh = math.sqrt(pw[6, 0] ** 2 + pw[6, 1] ** 2)
        wrist_out[i] = wr
        elbow_out[i] = el
        shoulder_out[i] = sh
        if wr < wrist_margin:
            viol += (wrist_margin - wr) * deg
            code |= CODE_WRIST
        if el < elbow_margin:
            viol += (elbow_margin - el) * deg
            code |= CODE_ELBOW
        if sh < shoulder_margin_mm:
            viol += (shoulder_margin_mm - sh) / 10.0
            code |= CODE_SHOULDER
        # capsules
        for k in range(K):
            for e in range(2):
                f = cap_frame[k, e]
                for r in range(3):
                    if f == 0:
                        seg[k, e, r] = cap_local[k, e, r]
                    else:
                        seg[k, e, r] = (pw[f - 1, r] + Rw[f - 1, r, 0] * cap_local[k, e, 0]
                                        + Rw[f - 1, r, 1] * cap_local[k, e, 1]
                                        + Rw[f - 1, r, 2] * cap_local[k, e, 2])
        worst = np.inf
        for k in range(K):
            g = cap_group[k]
            need = group_clearance[g]
            half_len = 0.5 * math.sqrt((seg[k, 1, 0] - seg[k, 0, 0]) ** 2
                                       + (seg[k, 1, 1] - seg[k, 0, 1]) ** 2
                                       + (seg[k, 1, 2] - seg[k, 0, 2]) ** 2)
            mx = 0.5 * (seg[k, 0, 0] + seg[k, 1, 0])
            my = 0.5 * (seg[k, 0, 1] + seg[k, 1, 1])
            mz = 0.5 * (seg[k, 0, 2] + seg[k, 1, 2])
            for j in range(B):
                if group_mask[g, box_group[j]] == 0:
                    continue
                # cheapest broad phase, base frame: the segment lies within half_len of
                # its midpoint, the box within box_r of its centre. It only skips pairs
                # that the box-frame bounds below skip too: mathematically those are at
                # least as large, and the 1e-6 mm margin covers their rounding (~1e-12
                # mm at 3 m), so the pairs computed, and every output, stay the same
                d2 = ((mx - box_center[j, 0]) ** 2 + (my - box_center[j, 1]) ** 2
                      + (mz - box_center[j, 2]) ** 2)
                if exact_clearance == 0:
                    # the same test without the square root: the distance at least reach
                    # (2e-6 mm more than the reach, the margin for the rounding of both
                    # forms) gives sphere >= 1e-6 below, so this skips only pairs that
                    # test skips, and those the box-frame bounds skip too
                    reach = half_len + box_r[j] + cap_radius[k] + need + 2e-6
                    if d2 >= reach * reach:
                        continue
                else:
                    sphere = math.sqrt(d2) - half_len - box_r[j] - cap_radius[k] - need
                    if sphere >= 1e-6 and sphere >= worst + 1e-6:
                        continue
                # box frame coordinates of both ends
                for r in range(3):
                    sa_ = 0.0
                    sb_ = 0.0
                    for m in range(3):
                        sa_ += box_R[j, m, r] * (seg[k, 0, m] - box_center[j, m])
                        sb_ += box_R[j, m, r] * (seg[k, 1, m] - box_center[j, m])
                    la[r] = sa_
                    lb[r] = sb_
                # broad phase: the segment lies within half_len of its midpoint, and
                # inside its own bounding box; either gives a lower bound
                dmid = _point_box_dist(0.5 * (la[0] + lb[0]), 0.5 * (la[1] + lb[1]),
                                       0.5 * (la[2] + lb[2]), box_half[j, 0],
                                       box_half[j, 1], box_half[j, 2])
                g2 = 0.0
                for r in range(3):
                    gap = max(min(la[r], lb[r]) - box_half[j, r],
                              -box_half[j, r] - max(la[r], lb[r]), 0.0)
                    g2 += gap * gap
                lower = max(dmid - half_len, math.sqrt(g2)) - cap_radius[k] - need
                if lower >= 0.0 and (exact_clearance == 0 or lower >= worst):
                    continue
                d = _segment_box_distance(la, lb, box_half[j], ts8) - cap_radius[k] - need
                if d < worst:
                    worst = d
                    clr_cap[i] = k
                    clr_box[i] = j
                if d < 0.0:
                    viol += -d / 10.0
                    code |= CODE_COLLISION
        clr_out[i] = worst
        # deflection: dp = J_e K^-1 J_e^T w, translational part
        if cut[i] != 0:
            for r in range(3):
                wb[r] = (base_T_wp[r, 0] * wrench_wp[i, 0] + base_T_wp[r, 1] * wrench_wp[i, 1]
                         + base_T_wp[r, 2] * wrench_wp[i, 2])
                wb[3 + r] = (base_T_wp[r, 0] * wrench_wp[i, 3]
                             + base_T_wp[r, 1] * wrench_wp[i, 4]
                             + base_T_wp[r, 2] * wrench_wp[i, 5])
            _elastic_columns(Rw, pw, J)
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            for c in range(24):
                t = 0.0
                for r in range(6):
                    t += J[r, c] * wb[r]
                t /= stiffness[c]
                d0 += J[0, c] * t
                d1 += J[1, c] * t
                d2 += J[2, c] * t
            defl_out[i] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        code_out[i] = code
        viol_out[i] = viol


@njit(cache=True)
def _pairwise_block(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo + n]`` for n <= 128: fewer than 8 values summed
    in order, else eight interleaved partial sums combined as a tree, the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """``numpy.sum`` of ``a[lo:lo + n]`` bit for bit: numpy's pairwise summation (more
    than 128 values split in two, the first part a multiple of 8 near half, each summed
    so and the two added; :func:`_pairwise_block` below that). Iterative, with explicit
    stacks (numba's cache does not load recursive functions reliably)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    t_lo = np.empty(200, np.int64)   # tasks: (start, count, 0 = sum it / 1 = add the two
    t_n = np.empty(200, np.int64)    # values on top of the value stack)
    t_op = np.empty(200, np.int64)
    vals = np.empty(100)
    nt = 1
    nv = 0
    t_lo[0] = lo
    t_n[0] = n
    t_op[0] = 0
    while nt > 0:
        nt -= 1
        l_ = t_lo[nt]
        m = t_n[nt]
        if t_op[nt] == 1:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        elif m <= 128:
            vals[nv] = _pairwise_block(a, l_, m)
            nv += 1
        else:
            m2 = m // 2
            m2 -= m2 % 8
            t_lo[nt] = l_          # add, after both halves
            t_n[nt] = m
            t_op[nt] = 1
            t_lo[nt + 1] = l_ + m2  # the second half, summed after the first
            t_n[nt + 1] = m - m2
            t_op[nt + 1] = 0
            t_lo[nt + 2] = l_
            t_n[nt + 2] = m2
            t_op[nt + 2] = 0
            nt += 3
    return vals[0]


@njit(cache=True)
def _np_maximum(a, b):
    """``numpy.maximum`` of two floats (NaN propagates; a when equal)."""
    return a if (a >= b or a != a) else b


@njit(cache=True)
def evaluate_placement(corners_world, ws_min, ws_max, stock_c_world, stock_h, fixed_c_world,
                       fixed_h, stock_c_base, fixed_c_base, fixed_R, all_h,
                       pos_wp, axis_wp, wrench_wp, cut, max_step, base_T_wp, world_T_wp, ref,
                       spin, status, geo, alpha, xyz, qidx, qsign, tcp, stiffness, ax_sign,
                       ax_off, lo, hi, limit_margin, wrist_margin, elbow_margin,
                       shoulder_margin_mm, cap_frame, cap_local, cap_radius, cap_group,
                       box_group, group_clearance, group_mask, exact_clearance,
                       axes_out, code_out, viol_out, defl_out, clr_out, clr_cap, clr_box,
                       limit_out, wrist_out, elbow_out, shoulder_out):
    """One placement on a pose set, everything ``PlacementProblem.evaluate`` computes for
    one status, in one call: the workspace excess of the stock's corners (world), the
    stock's overlap with the fixed boxes (:func:`stock_overlap`), the per-pose outputs of
    :func:`evaluate_poses` with the boxes (stock, then fixed; base frame) assembled here,
    and the reductions. The caller passes the matrix products (the corners, the stock's
    box centres in the world and the base frame, ``base_T_wp``) as numpy computes them,
    and the sums here are numpy's (:func:`_pairwise_sum`), so the results are those of
    the former numpy code bit for bit (tests/test_place_kernels.py).

    Returns (workspace excess mm, overlap mm, index of the overlapped fixed box or -1,
    graded violation, mean |dp| over the cutting poses, max |dp|): the mean and max are
    0 without cutting poses and inf when a pose is unreachable."""
    # workspace: sum over the corners of how far each lies outside the box, as
    # np.sum(np.maximum(ws_min - c, 0)) + np.sum(np.maximum(c - ws_max, 0))
    nc = corners_world.shape[0]
    ex = np.empty(3 * nc)
    for i in range(nc):
        for j in range(3):
            ex[3 * i + j] = _np_maximum(ws_min[j] - corners_world[i, j], 0.0)
    ws = _pairwise_sum(ex, 0, 3 * nc)
    for i in range(nc):
        for j in range(3):
            ex[3 * i + j] = _np_maximum(corners_world[i, j] - ws_max[j], 0.0)
    ws = ws + _pairwise_sum(ex, 0, 3 * nc)
    Rwp = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            Rwp[r, c] = world_T_wp[r, c]
    ov, ov_j = stock_overlap(stock_c_world, stock_h, Rwp, fixed_c_world, fixed_h)
    # the boxes in the base frame: the stock's (turned with the workpiece), then the fixed
    S = stock_c_base.shape[0]
    F = fixed_c_base.shape[0]
    bc = np.empty((S + F, 3))
    bR = np.empty((S + F, 3, 3))
    for i in range(S + F):
        for r in range(3):
            bc[i, r] = stock_c_base[i, r] if i < S else fixed_c_base[i - S, r]
            for c in range(3):
                bR[i, r, c] = base_T_wp[r, c] if i < S else fixed_R[i - S, r, c]
    evaluate_poses(pos_wp, axis_wp, wrench_wp, cut, max_step, base_T_wp, ref, spin, status,
                   geo, alpha, xyz, qidx, qsign, tcp, stiffness, ax_sign, ax_off, lo, hi,
                   limit_margin, wrist_margin, elbow_margin, shoulder_margin_mm,
                   cap_frame, cap_local, cap_radius, cap_group, bc, bR, all_h, box_group,
                   group_clearance, group_mask, exact_clearance, axes_out, code_out,
                   viol_out, defl_out, clr_out, clr_cap, clr_box, limit_out, wrist_out,
                   elbow_out, shoulder_out)
    n = pos_wp.shape[0]
    viol = _pairwise_sum(viol_out, 0, n) / max(1, n) + ws / 10.0 + ov / 10.0
    reach = True
    n_cut = 0
    for i in range(n):
        if code_out[i] & CODE_UNREACHABLE:
            reach = False
        if cut[i] != 0:
            n_cut += 1
    if not reach:
        return ws, ov, ov_j, viol, np.inf, np.inf
    if n_cut == 0:
        return ws, ov, ov_j, viol, 0.0, 0.0
    d = np.empty(n_cut)
    m = 0
    fmax = -np.inf
    for i in range(n):
        if cut[i] != 0:
            d[m] = defl_out[i]
            m += 1
            if defl_out[i] > fmax or defl_out[i] != defl_out[i]:
                fmax = defl_out[i]  # numpy's max: NaN once a value is (it stays)
    return ws, ov, ov_j, viol, _pairwise_sum(d, 0, n_cut) / n_cut, fmax

