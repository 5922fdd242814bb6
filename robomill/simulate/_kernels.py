"""Private numba kernel of the coupled simulation (robomill/simulate/simulation.py prepares every
array; this only computes, allocates nothing inside its loops, never prints).

One call runs the force time steps of a chunk of volume steps. Per time step:

1. the chip velocity in tool axes: the feed ``v_tool[k]`` (``w_tool[k]``) plus, with
   ``chip_mode``:

   - ``CHIP_REGENERATIVE``: the regenerative chip. The TCP twist displacement u (world
     axes) of every time step is kept in a ring buffer ``hist`` ``delay`` steps deep
     (``delay`` = steps_per_rev / z, one tooth period; linear interpolation when it is not
     whole); the chip of each flute segment is the feed per tooth plus
     d · (Δp + Δθ × r) = d · Δp + (r × d) · Δθ with Δu = u(t) − u(t − T), which is the
     kernel's eq. 9 with ``Δu / dt_chip`` added to the velocities (turned into tool axes).
     The force kernel drops a segment whose chip is ≤ h_min: the flute leaving the cut.
     With the surface memory (``segment_surface_kernel``) each node's chip is then
     reduced by the air gap its predecessor left one tooth period earlier,
     c = c1 + min(0, c(t - T)): the chip against the deepest surface of all earlier teeth
     (``pred``, ``surf_h``, ``surf_t``: the per-segment chips of one tooth period,
     stamped with ``state_i[I_STEP]``). The buffers restart (Δu measured from the entry,
     no memory for the first tooth period) after every gap (a rapid). A chip thicker than
     ``h_max`` (the cutter's radius) is taken as ``h_max`` and counted in ``n_capped``.
   - ``CHIP_ONE_PERIOD``: the same without the memory (the chip against the previous
     tooth only; for comparison).
   - ``CHIP_VELOCITY``: the TCP's vibration velocity of the previous step turned into tool
     axes (u̇ T, the low-frequency limit of the regenerative chip; for comparison).
   - ``CHIP_NONE``: the feed only;
2. the force (and, with ``with_moment``, the moment about the tip) of the flute segments
   on the volume step's engagement map: the force model's own kernel
   (``_force_kernels.segment_forces_kernel``) for one step, the spindle angle continuing;
3. with ``dynamics``, one exact zero-order-hold step of every mode of the elastic
   coordinates under the wrench in world axes (``vibration.modal_step``).

Modal models change along the path (``model_idx[k]``); the modal state is carried over in
physical coordinates: ``eta_new = Tr[m] eta_old`` with ``Tr[m] = Phi_mᵀ M_m Phi_(m-1)``.
Before a volume step with ``gap_s[k] > 0`` (after rapid moves, where no force steps run)
the modes decay freely over the gap, in closed form.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robomill.cutting import (
    MODE_LENGTH,
    classify_segments,
    map_prefix_counts,
    segment_forces_kernel,
    segment_surface_kernel,
    segment_wrench_kernel,
)
from robomill.robot import modal_step

# state_i slots
I_T = 0       # next time-step index
I_MODEL = 1   # current modal model
I_HIST = 2    # time steps in the regeneration buffer since its last restart
I_STEP = 3    # force time steps since the start (the surface memory's stamps)
N_STATE_I = 4

CHIP_NONE = 0
CHIP_VELOCITY = 1
CHIP_REGENERATIVE = 2   # one-period chip + surface memory (the default)
CHIP_ONE_PERIOD = 3     # u(t) - u(t - T) only: the chip against the previous tooth

CLASSIFY_BLOCK = 16
"""Time steps per classification of the segments (``run_chunk``'s ``block``; 0: the plain
test). Callers pass it explicitly: one compiled signature for all of them."""


@njit(cache=True)
def free_decay(omega, zeta, eta, deta, tau):
    """Exact free response of each underdamped mode over ``tau`` seconds."""
    for i in range(eta.shape[0]):
        w = omega[i]
        z = zeta[i]
        wd = w * math.sqrt(1.0 - z * z)
        e = math.exp(-z * w * tau)
        c = math.cos(wd * tau)
        s = math.sin(wd * tau)
        e0 = eta[i]
        d0 = deta[i]
        eta[i] = e * (e0 * c + (d0 + z * w * e0) / wd * s)
        deta[i] = e * (d0 * c - (z * w * d0 + w * w * e0) / wd * s)


@njit(cache=True)
def _transfer(T, x, tmp):
    m = x.shape[0]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += T[i, j] * x[j]
        tmp[i] = acc
    for i in range(m):
        x[i] = tmp[i]


@njit(cache=True)
def run_chunk(maps, k0, n_force, R_wt, R_pt, v_tool, w_tool, dt_chip, tab_idx, model_idx,
              gap_s, seg, s_bins, flute, coeffs, h_min, ds, mode, dphi, with_moment,
              A_all, g_all, b_all, om_all, ze_all, Tr_all, dynamics, chip_mode,
              delay, hist, state_i, state_f, eta, deta, tw, tv,
              out_force, out_moment, out_phi, out_u,
              row_any, vt, vr, f1, tq1, fl1, ph1, m1, wrench, tmp,
              seg_c, sb_c, fl_c, r_seg, r_c, seg_force, pred, surf_h, surf_t, id_c,
              h_max, n_capped, block):
    """Run the time steps of volume steps ``k0 .. k0 + len(maps) - 1`` (see the module
    docstring). ``R_wt[k]``: world_R_tool, ``R_pt[k]``: workpiece_R_tool. Outputs are
    written from time index ``state_i[I_T]``: force and moment in workpiece axes, the
    spindle angle, and (dynamics) the TCP twist displacement in world axes.

    With the regenerative chip and the length rule the segments are classified every
    ``block`` time steps (``classify_segments``: those that cannot touch material in the
    block dropped, those on material in every cell they can look up marked) and the
    force kernel runs on that selection (``segment_surface_kernel``'s ``sel``): the same
    numbers bit for bit as the plain test at every step, which ``block=0`` runs."""
    nk = maps.shape[0]
    n_s = maps.shape[2]
    n_a = maps.shape[1]
    fast = chip_mode == CHIP_REGENERATIVE and mode == MODE_LENGTH and block > 0
    # the classification's buffers (once per call, outside the loops)
    sel = np.zeros(seg.shape[0] + 1 if fast else 1, np.int64)
    pref = np.empty((n_a + 1 if fast else 1, n_s if fast else 1), np.int32)
    t = state_i[I_T]
    cur = state_i[I_MODEL]
    nh = state_i[I_HIST]
    stamp = state_i[I_STEP]
    phi = state_f[0]
    nb = hist.shape[0]
    d_int = int(math.floor(delay))
    d_frac = delay - d_int
    d_need = d_int + 1 if d_frac > 0.0 else d_int
    for kk in range(nk):
        k = k0 + kk
        mat = maps[kk]
        n = n_force[k]
        if dynamics:
            mi = model_idx[k]
            changed = False
            if mi > cur:
                for mm in range(cur + 1, mi + 1):
                    _transfer(Tr_all[mm], eta, tmp)
                    _transfer(Tr_all[mm], deta, tmp)
                cur = mi
                changed = True
            if gap_s[k] > 0.0:
                free_decay(om_all[cur], ze_all[cur], eta, deta, gap_s[k])
                changed = True
                nh = 0  # a new entry: the surface memory restarts
            if changed:  # the TCP twist (displacement, velocity) of the new state
                for c in range(6):
                    acc = 0.0
                    acd = 0.0
                    for i in range(eta.shape[0]):
                        acc += b_all[cur, i, c] * deta[i]
                        acd += b_all[cur, i, c] * eta[i]
                    tv[c] = acc
                    tw[c] = acd
        if n == 0:
            continue
        for j in range(n_s):
            row_any[j] = False
        for a in range(n_a):  # contiguous rows of the map; branch-free: vectorised
            for j in range(n_s):
                row_any[j] |= mat[a, j]
        # the segments that can touch material in this map (the map holds for all its time
        # steps): the force kernel then skips nothing
        n_act = 0
        for i in range(seg.shape[0]):
            j0 = s_bins[i, 0]
            if j0 < 0:
                continue
            j1 = min(s_bins[i, 1], n_s - 1)
            busy = False
            for jj in range(j0, j1 + 1):
                if row_any[jj]:
                    busy = True
                    break
            if not busy:
                continue
            for c in range(seg.shape[1]):
                seg_c[n_act, c] = seg[i, c]
            sb_c[n_act, 0] = s_bins[i, 0]
            sb_c[n_act, 1] = s_bins[i, 1]
            fl_c[n_act] = flute[i]
            id_c[n_act] = i
            for c in range(3):
                r_c[n_act, c] = r_seg[i, c]
            n_act += 1
        sg = seg_c[:n_act]
        sb = sb_c[:n_act]
        fl = fl_c[:n_act]
        idc = id_c[:n_act]
        out_fl = fl1
        ti = tab_idx[k]
        j_lo = 0
        j_hi = -1
        if fast and n_act > 0:  # the angle prefix counts of the rows with material
            while not row_any[j_lo]:
                j_lo += 1
            j_hi = n_s - 1
            while not row_any[j_hi]:
                j_hi -= 1
            map_prefix_counts(mat, pref, j_lo, j_hi)
        for step in range(n):
            if fast and step % block == 0:
                classify_segments(sg, sb, n_act, pref, j_lo, j_hi, n_s, phi, dphi,
                                  min(block, n - step), sel)
            for c in range(3):
                vt[0, c] = v_tool[k, c]
                vr[0, c] = w_tool[k, c]
            full = False
            if chip_mode == CHIP_REGENERATIVE or chip_mode == CHIP_ONE_PERIOD:
                # u(t) into the buffer; du = u(t) - u(t - T) (from the entry while the
                # buffer holds less than one tooth period)
                slot = nh % nb
                for c in range(6):
                    hist[slot, c] = tw[c]
                full = nh >= d_need
                if full:
                    i0 = (nh - d_int) % nb
                    i1 = (nh - d_int - 1) % nb
                    for c in range(6):
                        wrench[c] = tw[c] - ((1.0 - d_frac) * hist[i0, c]
                                             + d_frac * hist[i1, c])
                else:
                    i0 = (nh - min(nh, d_int)) % nb
                    for c in range(6):
                        wrench[c] = tw[c] - hist[i0, c]
                nh += 1
                inv = 1.0 / dt_chip[k]
                for c in range(3):  # wrench: scratch for du here, the wrench below
                    vt[0, c] += inv * (R_wt[k, 0, c] * wrench[0] + R_wt[k, 1, c] * wrench[1]
                                       + R_wt[k, 2, c] * wrench[2])
                    vr[0, c] += inv * (R_wt[k, 0, c] * wrench[3] + R_wt[k, 1, c] * wrench[4]
                                       + R_wt[k, 2, c] * wrench[5])
            elif chip_mode == CHIP_VELOCITY:
                for c in range(3):
                    vt[0, c] += R_wt[k, 0, c] * tv[0] + R_wt[k, 1, c] * tv[1] + R_wt[k, 2, c] * tv[2]
                    vr[0, c] += R_wt[k, 0, c] * tv[3] + R_wt[k, 1, c] * tv[4] + R_wt[k, 2, c] * tv[5]
            if fast:
                # the regenerative chip's pass (below) on the block's selection
                nxt = segment_surface_kernel(
                    sg, sb, fl, mat, row_any, vt, vr, dt_chip[k], phi, dphi, coeffs, h_min,
                    ds, mode, f1, tq1, out_fl, ph1, m1, with_moment, idc, pred, surf_h,
                    surf_t, stamp, full, delay, h_max, n_capped, sel)
            elif chip_mode == CHIP_REGENERATIVE:
                # the same pass with the chip against the surface the earlier teeth left
                nxt = segment_surface_kernel(sg, sb, fl, mat, row_any, vt, vr, dt_chip[k],
                                             phi, dphi, coeffs, h_min, ds, mode, f1, tq1,
                                             out_fl, ph1, m1, with_moment, idc, pred, surf_h,
                                             surf_t, stamp, full, delay, h_max, n_capped)
            elif with_moment:
                # the force and the moment about the tip in one pass (the kernel sums
                # r x dF with the segment table's r x t, r x d, r x n)
                nxt = segment_wrench_kernel(sg, sb, fl, mat, row_any, vt, vr, dt_chip[k],
                                            phi, dphi, coeffs, h_min, ds, mode, f1, tq1,
                                            out_fl, ph1, m1)
            else:
                nxt = segment_forces_kernel(sg, sb, fl, mat, row_any, vt, vr, dt_chip[k],
                                            phi, dphi, coeffs, h_min, ds, mode, f1, tq1,
                                            out_fl, ph1)
            for r in range(3):
                fw = R_wt[k, r, 0] * f1[0, 0] + R_wt[k, r, 1] * f1[0, 1] + R_wt[k, r, 2] * f1[0, 2]
                fp = R_pt[k, r, 0] * f1[0, 0] + R_pt[k, r, 1] * f1[0, 1] + R_pt[k, r, 2] * f1[0, 2]
                wrench[r] = fw
                out_force[t, r] = fp
                if with_moment:
                    mw = (R_wt[k, r, 0] * m1[0, 0] + R_wt[k, r, 1] * m1[0, 1]
                          + R_wt[k, r, 2] * m1[0, 2])
                    mp = (R_pt[k, r, 0] * m1[0, 0] + R_pt[k, r, 1] * m1[0, 1]
                          + R_pt[k, r, 2] * m1[0, 2])
                    wrench[3 + r] = mw
                    out_moment[t, r] = mp
                else:
                    wrench[3 + r] = 0.0
                    out_moment[t, r] = 0.0
            out_phi[t] = ph1[0]
            if dynamics:
                modal_step(A_all[ti], g_all[ti], b_all[cur], eta, deta, wrench, tw, tv)
                for c in range(6):
                    out_u[t, c] = tw[c]
            phi = nxt
            t += 1
            stamp += 1
    state_i[I_T] = t
    state_i[I_MODEL] = cur
    state_i[I_HIST] = nh
    state_i[I_STEP] = stamp
    state_f[0] = phi


@njit(cache=True)
def window_means(lo, hi, X, out):
    """out[p] = mean of X[lo[p]:hi[p]] (rows), 0 for an empty window."""
    for p in range(lo.shape[0]):
        a = lo[p]
        b = hi[p]
        for c in range(X.shape[1]):
            acc = 0.0
            for t in range(a, b):
                acc += X[t, c]
            out[p, c] = acc / (b - a) if b > a else 0.0


@njit(cache=True)
def window_ptp(lo, hi, X, out):
    """out[p] = the largest peak-to-peak over the columns of X[lo[p]:hi[p]]."""
    for p in range(lo.shape[0]):
        a = lo[p]
        b = hi[p]
        best = 0.0
        if b > a:
            for c in range(X.shape[1]):
                mn = X[a, c]
                mx = X[a, c]
                for t in range(a + 1, b):
                    v = X[t, c]
                    if v < mn:
                        mn = v
                    if v > mx:
                        mx = v
                if mx - mn > best:
                    best = mx - mn
        out[p] = best


# ---- streaming statistics: the per-sample windows and the per-revolution blocks, chunk by
# chunk of time steps (simulation.py's _Stats); each adds in time order, so a window split
# over chunks sums exactly as window_means / window_ptp over the whole series --------------

@njit(cache=True)
def window_accumulate(a, b, rows, X, acc):
    """acc[rows[i]] += the column sums of X[a[i]:b[i]] (added in row order)."""
    for i in range(rows.shape[0]):
        p = rows[i]
        for c in range(X.shape[1]):
            s = acc[p, c]
            for t in range(a[i], b[i]):
                s += X[t, c]
            acc[p, c] = s


@njit(cache=True)
def window_minmax(a, b, rows, X, mn, mx):
    """mn[rows[i]], mx[rows[i]]: the running column minima and maxima over X[a[i]:b[i]]."""
    for i in range(rows.shape[0]):
        p = rows[i]
        for c in range(X.shape[1]):
            lo = mn[p, c]
            hi = mx[p, c]
            for t in range(a[i], b[i]):
                v = X[t, c]
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
            mn[p, c] = lo
            mx[p, c] = hi


@njit(cache=True)
def block_accumulate(g0, per_block, F, M, U, n, f_sum, f_min, f_max, f_peak, m_sum, u_min,
                     u_max):
    """Revolution blocks (``per_block`` consecutive time steps, the block of global step g
    is g // per_block) of the time steps g0 .. g0 + len(F) - 1: counts, sums, minima and
    maxima of the force F, the peak |F|, the moment sum and the displacement's extremes."""
    for t in range(F.shape[0]):
        r = (g0 + t) // per_block
        n[r] += 1
        mag = 0.0
        for c in range(3):
            f = F[t, c]
            mag += f * f
            f_sum[r, c] += f
            if f < f_min[r, c]:
                f_min[r, c] = f
            if f > f_max[r, c]:
                f_max[r, c] = f
            m_sum[r, c] += M[t, c]
            u = U[t, c]
            if u < u_min[r, c]:
                u_min[r, c] = u
            if u > u_max[r, c]:
                u_max[r, c] = u
        mag = math.sqrt(mag)
        if mag > f_peak[r]:
            f_peak[r] = mag
