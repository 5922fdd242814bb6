"""Compiled kernel of the flute-segment cutting-force model (eqs. 8 to 10).

Private: :mod:`robomill.cutting.forces` validates and prepares every input; this kernel assumes
valid, C-contiguous float64 arrays and only computes. It never allocates inside its loops,
prints or reads globals.

Rotating-frame formulation: at spindle angle ``phi`` every segment vector is its
spindle-angle-0 vector turned by ``Rz(-phi)``. Instead of turning ~1500 segments per time
step, the kernel turns the two velocities by ``Rz(+phi)`` into the tool's co-rotating
frame (dot and cross products are invariant), evaluates

    h_i = dt * (d_i . v' + (r_i x d_i) . w')                       (eq. 9)
    F'  = sum_i db_i * (t_i (k_te + k_tc h) + d_i (k_de + k_dc h) + n_i (k_ne + k_nc h))

(eq. 10) in that frame, and turns the per-flute sums back with ``Rz(-phi)``. The torque
about z, ``(r_i x dF_i)_z``, is the same in both frames.

Engagement of a segment (``mode``):

- ``MODE_MIDPOINT`` (the paper's rule): the segment counts in full when the map cell of its
  midpoint holds material.
- ``MODE_LENGTH`` (default): the segment is the straight line between its end nodes in map
  coordinates (angle, s), with the chip varying linearly between the chips of its end
  nodes (eq. 9 with each node's d and r). It counts with the part of its length that lies
  on material cells *and* has h > h_min, walked cell by cell (a 2-D DDA, as in voxel
  traversal), and with the mean chip over that part. Most segments lie in one cell (one
  lookup); the walk only runs where a segment crosses a cell edge. This removes the
  midpoint rule's error of up to half a segment at every material boundary (1.2 % of the
  force at a_p = 3 mm with a 45 degree helix) and at the h = 0 line.

With the midpoint rule the chip is the midpoint's and a segment cuts only if h > h_min.

``segment_surface_kernel`` adds the surface memory of the simulation's regenerative chip:
each node's chip c1 from the velocities is reduced by the air gap that the node of the
preceding flute left at the same place one tooth period earlier, c = c1 + min(0, c(t - T))
(its docstring). It also caps the chip at ``h_max`` (the simulation passes the cutter's
radius), counting the capped segments: the surface memory alone does not bound a runaway
vibration, since at amplitudes far above the feed per tooth the chip is homogeneous in
the displacement (c(λu) = λc(u) once k h_feed is negligible), so an unstable loop grows
without limit; with the force of each segment bounded the damped modes are bounded too.
A tooth does not take a chip thicker than the cutter's radius from the material in
front of it; a cut that reaches the cap is outside what the model describes (the
simulation reports it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# column layout of the packed per-segment table ``seg`` (float64, (n_seg, N_COLS)); the
# columns each rule reads are kept together
C_TH0 = 0    # angle of the first end node at phi = 0, [0, 2*pi)
C_DTH = 1    # signed angle from the first to the second end node
C_S0 = 2     # profile s of the first end node, mm
C_DS = 3     # s of the second end node minus s of the first, mm
C_DA = 4     # d at the first end node
C_RXDA = 7   # r x d at the first end node
C_DB_ = 10   # d at the second end node
C_RXDB = 13  # r x d at the second end node
C_THETA = 16  # angle of the midpoint at phi = 0, [0, 2*pi)
C_D = 17     # d of the segment (eq. 6)
C_RXD = 20   # r x d of the segment
C_T = 23     # t (eq. 4)
C_N = 26     # n (eq. 7)
C_MZ = 29    # (r x t)_z, (r x d)_z, (r x n)_z
C_DB = 32    # db (eq. 3), mm
C_RXT = 33   # r x t (moment about the tip per unit force along t)
C_RXDM = 36  # r x d
C_RXNM = 39  # r x n
N_COLS = 42

MODE_MIDPOINT = 0
MODE_LENGTH = 1

TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True, inline="always")
def _material(material, k, j, n_angle, n_s):
    """Map cell (k mod n_angle, j); no material outside 0 <= j < n_s."""
    if j < 0 or j >= n_s:
        return False
    if k < 0:
        k += n_angle
    elif k >= n_angle:
        k -= n_angle
    return material[k, j]


@njit(cache=True, nogil=True, error_model="numpy")
def engaged_integrals(material, ua, du, va, dv, ha, hb, h_min):
    """Follow a segment, the straight line from (ua, va) to (ua + du, va + dv) in map cell
    units (angle bins, s bins; 0 <= ua <= n_angle), with the chip varying linearly from
    ``ha`` to ``hb`` along it. Returns (w, wh): the fraction of its length that lies on
    material cells with h > h_min, and the integral of h over that part (in units of the
    segment length)."""
    # the part with a chip: h(t) = ha + (hb - ha) t > h_min, an interval [ta, tb] of [0, 1]
    if ha > h_min:
        ta = 0.0
        tb = 1.0 if hb > h_min else (ha - h_min) / (ha - hb)
    elif hb > h_min:
        ta = (h_min - ha) / (hb - ha)
        tb = 1.0
    else:
        return 0.0, 0.0
    n_angle = material.shape[0]
    n_s = material.shape[1]
    k = int(math.floor(ua))
    j = int(math.floor(va))
    kb = int(math.floor(ua + du))
    jb = int(math.floor(va + dv))
    dh = hb - ha
    if k == kb and j == jb:
        if not _material(material, k, j, n_angle, n_s):
            return 0.0, 0.0
        w = tb - ta
        return w, w * (ha + dh * 0.5 * (ta + tb))
    # walk the cells the line crosses (Amanatides & Woo)
    inf = 1e300
    if du > 0.0:
        step_k = 1
        t_k = (k + 1 - ua) / du
        dt_k = 1.0 / du
    elif du < 0.0:
        step_k = -1
        t_k = (k - ua) / du
        dt_k = -1.0 / du
    else:
        step_k = 0
        t_k = inf
        dt_k = inf
    if dv > 0.0:
        step_j = 1
        t_j = (j + 1 - va) / dv
        dt_j = 1.0 / dv
    elif dv < 0.0:
        step_j = -1
        t_j = (j - va) / dv
        dt_j = -1.0 / dv
    else:
        step_j = 0
        t_j = inf
        dt_j = inf
    n_cells = abs(kb - k) + abs(jb - j) + 1
    t0 = 0.0
    w = 0.0
    wh = 0.0
    for _ in range(n_cells):
        t1 = min(t_k, t_j, 1.0)
        lo = max(t0, ta)
        hi = min(t1, tb)
        if hi > lo and _material(material, k, j, n_angle, n_s):
            w += hi - lo
            wh += (hi - lo) * (ha + dh * 0.5 * (lo + hi))
        if t1 >= 1.0:
            break
        t0 = t1
        if t_k <= t_j:
            k += step_k
            t_k += dt_k
        else:
            j += step_j
            t_j += dt_j
    return w, wh


@njit(cache=True, nogil=True, error_model="numpy")
def segment_forces_kernel(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip,
                          phi0, dphi, coeffs, h_min, ds_map, mode, out_force, out_torque,
                          out_flute, out_phi):
    """Evaluate ``out_force.shape[0]`` time steps (force, torque about z, per-flute force).

    seg (n_seg, N_COLS) float64   packed segment table (see the column constants)
    s_bins (n_seg, 2) int64        first and last s bin a segment touches (midpoint rule:
                                   both the midpoint's); -1 -1 where beyond the map
    flute (n_seg,) int64           flute index of each segment
    material (n_angle, n_s) bool   engagement map, angle bin k = [k, k+1) * 2*pi/n_angle
    row_any (n_s,) bool            material[:, j].any(): rows without material are skipped
    v_trans (m, 3), v_rot (m, 3)   mm/s, rad/s in tool axes; m = 1 (constant) or n_steps
    dt_chip                        1 / (n * z), s (eq. 8)
    phi0, dphi                     spindle angle of step 0 and its increment per step, rad
    coeffs (6,)                    k_te, k_tc, k_de, k_dc, k_ne, k_nc (N/mm, N/mm^2)
    h_min                          a chip thinner than this (mm) is no chip
    ds_map                         s bin of the map, mm
    mode                           MODE_MIDPOINT or MODE_LENGTH
    out_force (n_steps, 3), out_torque (n_steps,), out_flute (n_steps, n_flutes, 3),
    out_phi (n_steps,)             written (not accumulated)

    Returns the spindle angle after the last step, wrapped to [0, 2*pi).
    """
    no_moment = np.empty((1, 3))  # once per call, not in the loops
    i0 = np.zeros(1, np.int64)
    return _forces_core(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip, phi0,
                        dphi, coeffs, h_min, ds_map, mode, out_force, out_torque, out_flute,
                        out_phi, no_moment, False, False, i0, i0, np.zeros((1, 1, 2)),
                        np.zeros((1, 1), np.int64), 0, False, 0.0, math.inf, i0, None)


@njit(cache=True, nogil=True, error_model="numpy")
def segment_wrench_kernel(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip,
                          phi0, dphi, coeffs, h_min, ds_map, mode, out_force, out_torque,
                          out_flute, out_phi, out_moment):
    """As :func:`segment_forces_kernel`, and also the moment of the cutting forces about
    the tool tip, ``out_moment (n_steps, 3)`` N*mm in tool axes (its z is the torque)."""
    i0 = np.zeros(1, np.int64)
    return _forces_core(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip, phi0,
                        dphi, coeffs, h_min, ds_map, mode, out_force, out_torque, out_flute,
                        out_phi, out_moment, True, False, i0, i0, np.zeros((1, 1, 2)),
                        np.zeros((1, 1), np.int64), 0, False, 0.0, math.inf, i0, None)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def segment_surface_kernel(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip,
                           phi0, dphi, coeffs, h_min, ds_map, mode, out_force, out_torque,
                           out_flute, out_phi, out_moment, want_moment, seg_id, pred, surf_h,
                           surf_t, stamp0, use_prev, delay, h_max, n_capped, sel=None):
    """As :func:`segment_wrench_kernel` (``want_moment``: also the moment), with the chip
    measured against the surface that the earlier teeth left (*surface memory*).

    ``v_trans``/``v_rot`` give each node's one-period chip c1 = feed per tooth +
    d . (u(t) - u(t - T)) (eq. 9, as the other kernels). With the unclipped chip c of the
    node of the preceding flute at the same place one tooth period earlier (``pred``), the
    chip is c = c1 + min(0, c(t - T)): a tooth that passed through the air (c < 0) left
    the surface where the tooth before it had cut, so this tooth's chip is reduced by that
    gap. Unrolled, c(t) = min over k >= 1 of (k h_feed + d . (u(t) - u(t - k T))), the
    chip against the deepest of all earlier teeth since the buffer's restart.

    seg_id (n_seg,) int64           index of each row of ``seg`` in the full segment table
    pred (n_full,) int64            the full-table index of the segment of the preceding
                                    flute at the same height (``surface_predecessors``)
    surf_h (nb, n_full, 2) float64  unclipped chips of the end nodes (midpoint rule: [0]),
    surf_t (nb, n_full) int64       and the step stamp they were written at, ring-buffered
                                    by stamp % nb (nb >= floor(delay) + 2)
    stamp0                          stamp of the first step (one per time step, increasing)
    use_prev                        the buffer holds a full tooth period (else c = c1)
    delay                           tooth period in time steps (steps_per_rev / z; linear
                                    interpolation between two stamps when not whole)
    h_max                           the largest chip, mm (the simulation: the cutter's
                                    radius); a thicker one is taken as h_max and counted
    n_capped (1,) int64             += the segments whose chip was capped

    A node whose predecessor's entry is missing (not evaluated at that stamp: off the
    material) has no memory (c = c1).

    Unlike the other kernels this one does not skip rows of ``seg`` whose s bins hold no
    material (``row_any``): the caller passes only segments that touch a row with material
    (the simulation's loop compacts the table per engagement map), so the check would be
    repeated for every segment at every step (about 15 % of the kernel's time).

    sel (1 + n_seg,) int64          optional: run on a selection of the rows of ``seg``
                                    only, in its order: ``sel[0]`` rows, ``sel[1 + ii] =
                                    2 * row + known``, ``known`` telling that the row lies
                                    on material in every cell it can look up at every one
                                    of these steps (its engagement test is then skipped).
                                    From :func:`classify_segments` (``MODE_LENGTH``), which
                                    drops only segments that the plain test skips at every
                                    step before touching anything: the results are bit for
                                    bit those without ``sel``."""
    # literal flags: numba compiles a core for each with the other branches pruned (a
    # runtime flag in the segment loop costs about half the kernel's time); so it does for
    # sel None or not
    if want_moment:
        return _forces_core(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip,
                            phi0, dphi, coeffs, h_min, ds_map, mode, out_force, out_torque,
                            out_flute, out_phi, out_moment, True, True, seg_id, pred, surf_h,
                            surf_t, stamp0, use_prev, delay, h_max, n_capped, sel)
    return _forces_core(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip, phi0,
                        dphi, coeffs, h_min, ds_map, mode, out_force, out_torque, out_flute,
                        out_phi, out_moment, False, True, seg_id, pred, surf_h, surf_t,
                        stamp0, use_prev, delay, h_max, n_capped, sel)


@njit(cache=True, nogil=True)
def map_prefix_counts(material, pref, j_lo, j_hi):
    """pref[a, j] = the material cells of row j in angle bins 0 .. a - 1, for the rows
    j_lo <= j <= j_hi (pref (n_angle + 1, n_s) int32; other rows are not written), for
    :func:`classify_segments`."""
    n_a = material.shape[0]
    for j in range(j_lo, j_hi + 1):
        pref[0, j] = 0
    for a in range(n_a):  # contiguous rows: vectorised
        for j in range(j_lo, j_hi + 1):
            pref[a + 1, j] = pref[a, j] + material[a, j]


@njit(cache=True, nogil=True, inline="always")
def _cyclic_count(pref, j, k0, n, n_a, j_lo, j_hi):
    """Material cells of row j in the n (<= n_a) angle bins k0, k0 + 1, ... (mod n_a);
    rows outside j_lo .. j_hi hold none."""
    if j < j_lo or j > j_hi:
        return 0
    k = k0 % n_a
    if k < 0:
        k += n_a
    e = k + n
    if e <= n_a:
        return pref[e, j] - pref[k, j]
    return pref[n_a, j] - pref[k, j] + pref[e - n_a, j]


# a margin in angle bins around the angles a segment visits: far above the rounding of the
# kernel's angles (its spindle angle accumulates one rounding per step, ~1e-15 rad), far
# below a bin
CLASSIFY_MARGIN_BINS = 1e-6


@njit(cache=True, nogil=True)
def classify_segments(seg, s_bins, n_act, pref, j_lo, j_hi, n_s, phi0, dphi, n_steps, sel):
    """Which rows of ``seg[:n_act]`` the length rule (``MODE_LENGTH``) can find on material
    in the ``n_steps`` time steps from spindle angle ``phi0`` (the angle the kernel
    evaluates at the first of them; ``dphi`` per step), given the map's prefix counts
    ``pref`` (:func:`map_prefix_counts`, rows ``j_lo .. j_hi``: the others hold no
    material). Writes the selection for :func:`segment_surface_kernel` to ``sel``
    (``sel[0]`` rows kept, in order; ``sel[1 + ii] = 2 * row + known``, known: all the
    cells that the row can look up hold material).

    A segment whose angle span is below one bin (|du| < 1) and whose s bins j0, j1 are at
    most one apart is a "short" segment at every step: the kernel looks up the (at most
    2 x 2) cells (k, j0), (kb, j0), (k, j1), (kb, j1) with k = floor(ua) and kb =
    floor(ua + du) (mod n_angle). Over the steps, ua falls from ua0 by one step's angle per
    step, so k and kb stay in the bins of [ua0 - travel + min(0, du), ua0 + max(0, du)],
    widened by ``CLASSIFY_MARGIN_BINS``. If none of those cells of rows j0 and j1 hold
    material the kernel skips the segment at every step (before its chip or surface
    memory): dropped. If all do (and j1 < n_s) every step takes the all-material branch:
    ``known``. Anything else, or a longer segment, is kept for the plain test."""
    n_a = pref.shape[0] - 1
    ang_scale = n_a / TWO_PI
    travel = (n_steps - 1) * dphi * ang_scale
    phi_w = phi0 % TWO_PI
    n_sel = 0
    lim = 1.0 - 2.0 * CLASSIFY_MARGIN_BINS
    for i in range(n_act):
        j0 = s_bins[i, 0]
        j1 = s_bins[i, 1]
        du = seg[i, C_DTH] * ang_scale
        if not (du < lim and du > -lim and j1 - j0 <= 1):
            n_sel += 1
            sel[n_sel] = 2 * i
            continue
        ua0 = (seg[i, C_TH0] - phi_w) * ang_scale
        lo = ua0 - travel + min(0.0, du) - CLASSIFY_MARGIN_BINS
        hi = ua0 + max(0.0, du) + CLASSIFY_MARGIN_BINS
        klo = int(math.floor(lo))
        n = int(math.floor(hi)) - klo + 1
        if n > n_a:
            n = n_a
        c0 = _cyclic_count(pref, j0, klo, n, n_a, j_lo, j_hi)
        if j1 == j0:
            c1 = c0
        elif j1 < n_s:
            c1 = _cyclic_count(pref, j1, klo, n, n_a, j_lo, j_hi)
        else:
            c1 = -1  # cells beyond the map: no material, never all
        if c0 == 0 and c1 <= 0:
            continue
        n_sel += 1
        sel[n_sel] = 2 * i + (c0 == n and c1 == n)
    sel[0] = n_sel
    return n_sel


def surface_predecessors(flute: np.ndarray, n_flutes: int) -> np.ndarray:
    """For each segment (stored flute by flute, every flute cut alike, evenly spaced), the
    index of the segment at the same height on the preceding flute: the one that passed the
    same place one tooth period earlier (flute j + 1 follows flute j in the M03 turn)."""
    flute = np.asarray(flute, dtype=np.int64)
    n = len(flute)
    if n % n_flutes or not np.array_equal(
            flute, np.repeat(np.arange(n_flutes, dtype=np.int64), n // n_flutes)):
        raise ValueError("surface memory needs equal flutes stored flute by flute")
    per = n // n_flutes
    idx = np.arange(n, dtype=np.int64)
    return np.ascontiguousarray((idx - per) % n)


@njit(cache=True, nogil=True, error_model="numpy")
def _forces_core(seg, s_bins, flute, material, row_any, v_trans, v_rot, dt_chip, phi0, dphi,
                 coeffs, h_min, ds_map, mode, out_force, out_torque, out_flute, out_phi,
                 out_moment, want_moment, mem, seg_id, pred, surf_h, surf_t, stamp0, use_prev,
                 delay, h_max, n_capped, sel):
    n_steps = out_force.shape[0]
    n_seg = seg.shape[0]
    n_angle = material.shape[0]
    n_s = material.shape[1]
    n_fl = out_flute.shape[1]
    ang_scale = n_angle / TWO_PI
    s_scale = 1.0 / ds_map
    k_te = coeffs[0]
    k_tc = coeffs[1]
    k_de = coeffs[2]
    k_dc = coeffs[3]
    k_ne = coeffs[4]
    k_nc = coeffs[5]
    mv = v_trans.shape[0]
    mw = v_rot.shape[0]
    phi_base = phi0 % TWO_PI
    d_int = int(math.floor(delay))
    d_frac = delay - d_int
    has_b = d_frac > 0.0
    nb = surf_t.shape[0]
    n_it = n_seg
    if sel is not None:  # a selection of the rows (segment_surface_kernel)
        n_it = sel[0]
    for step in range(n_steps):
        phi = (phi_base + step * dphi) % TWO_PI
        # the surface memory's rows: this step's, and the one (two) a tooth period back
        stamp = stamp0 + step
        row = stamp % nb
        t_a = stamp - d_int
        t_b = t_a - 1
        r_a = t_a % nb
        r_b = t_b % nb
        out_phi[step] = phi
        c = math.cos(phi)
        s = math.sin(phi)
        iv = step if mv > 1 else 0
        iw = step if mw > 1 else 0
        # velocities in the co-rotating frame: Rz(+phi) v
        vx = c * v_trans[iv, 0] - s * v_trans[iv, 1]
        vy = s * v_trans[iv, 0] + c * v_trans[iv, 1]
        vz = v_trans[iv, 2]
        wx = c * v_rot[iw, 0] - s * v_rot[iw, 1]
        wy = s * v_rot[iw, 0] + c * v_rot[iw, 1]
        wz = v_rot[iw, 2]
        for f in range(n_fl):
            out_flute[step, f, 0] = 0.0
            out_flute[step, f, 1] = 0.0
            out_flute[step, f, 2] = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        # per-flute sums in registers, flushed when the flute changes (segments are stored
        # flute by flute, but any order is correct)
        cur = -1
        ax = 0.0
        ay = 0.0
        az = 0.0
        for ii in range(n_it):
            if sel is not None:
                v = sel[1 + ii]
                i = v >> 1
                known = (v & 1) == 1
            else:
                i = ii
                known = False
            j0 = s_bins[i, 0]
            j1 = s_bins[i, 1]
            if j0 < 0:
                continue
            if not mem:  # the surface kernel's callers pass only such segments
                busy = False
                for jj in range(j0, min(j1, n_s - 1) + 1):
                    if row_any[jj]:
                        busy = True
                        break
                if not busy:
                    continue
            if mode == MODE_MIDPOINT:
                a = seg[i, C_THETA] - phi
                if a < 0.0:
                    a += TWO_PI
                k = int(a * ang_scale)
                if k >= n_angle:
                    k = n_angle - 1
                if not material[k, j0]:
                    continue
                h = dt_chip * (seg[i, C_D] * vx + seg[i, C_D + 1] * vy + seg[i, C_D + 2] * vz
                               + seg[i, C_RXD] * wx + seg[i, C_RXD + 1] * wy
                               + seg[i, C_RXD + 2] * wz)
                if mem:
                    g = seg_id[i]
                    if use_prev:
                        p = pred[g]
                        if surf_t[r_a, p] == t_a and (not has_b or surf_t[r_b, p] == t_b):
                            ma = surf_h[r_a, p, 0]
                            if has_b:
                                ma = (1.0 - d_frac) * ma + d_frac * surf_h[r_b, p, 0]
                            if ma < 0.0:
                                h += ma
                    surf_h[row, g, 0] = h
                    surf_t[row, g] = stamp
                if h <= h_min:
                    continue
                if h > h_max:
                    h = h_max
                    n_capped[0] += 1
                w = 1.0
                wh = h
            else:
                if known:  # on material in every cell it can look up (classified)
                    all_in = True
                    ua = 0.0
                    du = 0.0
                else:
                    a = seg[i, C_TH0] - phi
                    if a < 0.0:
                        a += TWO_PI
                    ua = a * ang_scale
                    du = seg[i, C_DTH] * ang_scale
                    k = int(ua)
                    ub = ua + du
                    kb = int(ub) if ub >= 0.0 else int(math.floor(ub))
                    # the (at most 2 x 2) cells around a short segment: none on material ->
                    # skip; all on material -> no walk needed
                    all_in = False
                    if kb - k <= 1 and k - kb <= 1 and j1 - j0 <= 1:
                        # as _material, without its branches: 0 <= j0 < n_s (skipped above
                        # otherwise), k in [0, n_angle] and kb within one bin of it, so one
                        # wrap each (booleans as 0/1); bitwise | and & keep it branch-free
                        kw = k - n_angle * (k >= n_angle)
                        kbw = kb + n_angle * (kb < 0) - n_angle * (kb >= n_angle)
                        m00 = material[kw, j0]
                        m10 = material[kbw, j0]
                        if j1 < n_s:
                            m01 = material[kw, j1]
                            m11 = material[kbw, j1]
                        else:
                            m01 = False
                            m11 = False
                        if not (m00 | m10 | m01 | m11):
                            continue
                        all_in = m00 & m10 & m01 & m11
                ha = dt_chip * (seg[i, C_DA] * vx + seg[i, C_DA + 1] * vy
                                + seg[i, C_DA + 2] * vz + seg[i, C_RXDA] * wx
                                + seg[i, C_RXDA + 1] * wy + seg[i, C_RXDA + 2] * wz)
                hb = dt_chip * (seg[i, C_DB_] * vx + seg[i, C_DB_ + 1] * vy
                                + seg[i, C_DB_ + 2] * vz + seg[i, C_RXDB] * wx
                                + seg[i, C_RXDB + 1] * wy + seg[i, C_RXDB + 2] * wz)
                if mem:
                    g = seg_id[i]
                    if use_prev:
                        p = pred[g]
                        if surf_t[r_a, p] == t_a and (not has_b or surf_t[r_b, p] == t_b):
                            ma = surf_h[r_a, p, 0]
                            mb = surf_h[r_a, p, 1]
                            if has_b:
                                ma = (1.0 - d_frac) * ma + d_frac * surf_h[r_b, p, 0]
                                mb = (1.0 - d_frac) * mb + d_frac * surf_h[r_b, p, 1]
                            if ma < 0.0:
                                ha += ma
                            if mb < 0.0:
                                hb += mb
                    surf_h[row, g, 0] = ha
                    surf_h[row, g, 1] = hb
                    surf_t[row, g] = stamp
                if ha > h_max or hb > h_max:  # after the memory, which keeps the chip itself
                    ha = min(ha, h_max)
                    hb = min(hb, h_max)
                    n_capped[0] += 1
                if all_in:
                    if ha > h_min:
                        if hb > h_min:
                            w = 1.0
                            wh = 0.5 * (ha + hb)
                        else:  # chip on [0, w)
                            w = (ha - h_min) / (ha - hb)
                            wh = w * (ha + 0.5 * w * (hb - ha))
                    elif hb > h_min:  # chip on (1 - w, 1]
                        w = (hb - h_min) / (hb - ha)
                        wh = w * (hb - 0.5 * w * (hb - ha))
                    else:
                        continue
                else:
                    w, wh = engaged_integrals(material, ua, du, seg[i, C_S0] * s_scale,
                                              seg[i, C_DS] * s_scale, ha, hb, h_min)
                    if w <= 0.0:
                        continue
            db = seg[i, C_DB]
            ft = (k_te * w + k_tc * wh) * db
            fd = (k_de * w + k_dc * wh) * db
            fn = (k_ne * w + k_nc * wh) * db
            fl = flute[i]
            if fl != cur:
                if cur >= 0:
                    out_flute[step, cur, 0] += ax
                    out_flute[step, cur, 1] += ay
                    out_flute[step, cur, 2] += az
                cur = fl
                ax = 0.0
                ay = 0.0
                az = 0.0
            ax += seg[i, C_T] * ft + seg[i, C_D] * fd + seg[i, C_N] * fn
            ay += seg[i, C_T + 1] * ft + seg[i, C_D + 1] * fd + seg[i, C_N + 1] * fn
            az += seg[i, C_T + 2] * ft + seg[i, C_D + 2] * fd + seg[i, C_N + 2] * fn
            if want_moment:
                mx += seg[i, C_RXT] * ft + seg[i, C_RXDM] * fd + seg[i, C_RXNM] * fn
                my += (seg[i, C_RXT + 1] * ft + seg[i, C_RXDM + 1] * fd
                       + seg[i, C_RXNM + 1] * fn)
            mz += seg[i, C_MZ] * ft + seg[i, C_MZ + 1] * fd + seg[i, C_MZ + 2] * fn
        if cur >= 0:
            out_flute[step, cur, 0] += ax
            out_flute[step, cur, 1] += ay
            out_flute[step, cur, 2] += az
        # back to tool axes: Rz(-phi)
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for f in range(n_fl):
            px = out_flute[step, f, 0]
            py = out_flute[step, f, 1]
            qx = c * px + s * py
            qy = -s * px + c * py
            out_flute[step, f, 0] = qx
            out_flute[step, f, 1] = qy
            fx += qx
            fy += qy
            fz += out_flute[step, f, 2]
        out_force[step, 0] = fx
        out_force[step, 1] = fy
        out_force[step, 2] = fz
        out_torque[step] = mz
        if want_moment:
            out_moment[step, 0] = c * mx + s * my
            out_moment[step, 1] = -s * mx + c * my
            out_moment[step, 2] = mz
    return (phi_base + n_steps * dphi) % TWO_PI
