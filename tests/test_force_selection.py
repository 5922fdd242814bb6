"""The simulation loop's selection of flute segments (issue 15, speed): every few time steps
``classify_segments`` drops the segments that cannot touch material and marks those that
lie on material in every cell they can look up, and the force kernel then runs on that
selection. It must change nothing: the loop with the selection (``block`` > 0) against the
plain per-step engagement test (``block=0``), bit for bit, on random engagement maps with
the regenerative chip, the surface memory and a mode coupled in; and the classification
itself against a slow loop that repeats the kernel's per-step cell lookups."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robomill.cutting import classify_segments, map_prefix_counts
from robomill.cutting.flutes import flute_segments
from robomill.cutting.forces import ForceModel
from robomill.cutting.materials import get_material
from robomill.cutting.toolshape import ToolShape
from robomill.simulate import _kernels as SK
from robomill.simulate.simulation import zoh_transition

TABLE3 = get_material().coefficients
TWO_PI = 2.0 * math.pi


def _random_maps(rng, n_k: int, n_a: int, n_s: int) -> np.ndarray:
    """Maps whose rows hold material on one or two random angle intervals (wrapping) up to
    a random depth, with random single cells flipped in some, and an empty one."""
    maps = np.zeros((n_k, n_a, n_s), np.bool_)
    for kk in range(n_k):
        if kk == 2:
            continue  # no material at all
        depth = int(rng.integers(1, n_s))
        for j in range(depth):
            for _ in range(int(rng.integers(1, 3))):
                a0 = int(rng.integers(0, n_a))
                n = int(rng.integers(0, n_a + 1))
                maps[kk, (a0 + np.arange(n)) % n_a, j] = True
        if kk % 2:
            flip = rng.random((n_a, n_s)) < 0.02
            maps[kk] ^= flip
    return maps


def _loop(fm: ForceModel, maps: np.ndarray, n_force: np.ndarray, block: int,
          with_moment: bool = True) -> dict:
    """``run_chunk`` over ``maps`` (one volume step each, ``n_force`` time steps each) with
    a slot feed along x, one 300 Hz mode along x and one along y coupled in through the
    regenerative chip; returns every output and state array."""
    spr = fm.steps_per_rev
    z = fm.n_flutes
    rpm = 6000.0
    dtf = 60.0 / (rpm * spr)
    dt_chip = 60.0 / (rpm * z)
    om = np.array([2 * math.pi * 300.0, 2 * math.pi * 420.0])
    ze = np.array([0.03, 0.03])
    b = np.zeros((2, 6))
    b[0, 0] = b[1, 1] = 1.0 / math.sqrt(2.0e3 / om[0] ** 2)  # ~0.5 um/N
    A, g = zoh_transition(om, ze, dtf)
    K = len(maps)
    T = int(n_force.sum())
    n_s = maps.shape[2]
    s_bins = fm._s_bins(n_s)  # noqa: SLF001
    nseg = len(fm.segments)
    delay = spr / z
    nb = int(math.floor(delay)) + 2
    eye = np.repeat(np.eye(3)[None], K, axis=0)
    v = np.repeat(np.array([[0.08 / dt_chip, 0.0, 0.0]]), K, axis=0)
    out = dict(force=np.zeros((T, 3)), moment=np.zeros((T, 3)), phi=np.zeros(T),
               u=np.zeros((T, 6)), state_i=np.zeros(SK.N_STATE_I, np.int64),
               state_f=np.array([0.3]), eta=np.zeros(2), deta=np.zeros(2), tw=np.zeros(6),
               tv=np.zeros(6), hist=np.zeros((nb, 6)), surf_h=np.zeros((nb, nseg, 2)),
               surf_t=np.full((nb, nseg), -1, np.int64), n_capped=np.zeros(1, np.int64))
    gap = np.zeros(K)
    gap[K // 2] = 0.01  # a rapid in the middle: the memory restarts
    SK.run_chunk(
        maps, 0, n_force, eye, eye, v, np.zeros((K, 3)), np.full(K, dt_chip),
        np.zeros(K, np.int64), np.zeros(K, np.int64), gap,
        fm._seg, s_bins, fm._flute, fm._coeffs, fm.h_min_mm, fm.ds_mm,  # noqa: SLF001
        fm._mode, TWO_PI / spr, with_moment,  # noqa: SLF001
        np.ascontiguousarray(A[None]), np.ascontiguousarray(g[None]),
        np.ascontiguousarray(b[None]), om[None].copy(), ze[None].copy(),
        np.eye(2)[None].copy(), True, SK.CHIP_REGENERATIVE, delay, out["hist"],
        out["state_i"], out["state_f"], out["eta"], out["deta"], out["tw"], out["tv"],
        out["force"], out["moment"], out["phi"], out["u"],
        row_any=np.zeros(n_s, np.bool_), vt=np.zeros((1, 3)), vr=np.zeros((1, 3)),
        f1=np.zeros((1, 3)), tq1=np.zeros(1), fl1=np.zeros((1, z, 3)), ph1=np.zeros(1),
        m1=np.zeros((1, 3)), wrench=np.zeros(6), tmp=np.zeros(2),
        seg_c=np.zeros_like(fm._seg), sb_c=np.zeros_like(s_bins),  # noqa: SLF001
        fl_c=np.zeros_like(fm._flute),  # noqa: SLF001
        r_seg=np.ascontiguousarray(fm.segments.r, dtype=np.float64),
        r_c=np.zeros((nseg, 3)), seg_force=np.zeros((1, nseg, 3)),
        pred=np.ascontiguousarray((np.arange(nseg) - nseg // z) % nseg),
        surf_h=out["surf_h"], surf_t=out["surf_t"], id_c=np.zeros(nseg, np.int64),
        h_max=6.0, n_capped=out["n_capped"], block=block)
    return out


@pytest.mark.parametrize("shape, spr, helix", [
    (ToolShape(12.0, 0.0, 8.0), 360, 45.0),   # end mill: one angle bin per step
    (ToolShape(12.0, 6.0, 10.0), 360, 30.0),  # ball-nose: short and long segments
    (ToolShape(10.0, 1.0, 6.0), 97, 40.0),    # 3.7 bins per step, a non-integer delay
])
def test_selection_gives_the_plain_tests_numbers_bit_for_bit(shape, spr, helix):
    """Random maps (intervals, flipped cells, an empty map), volume steps of 0 to 150 time
    steps (not multiples of the block), the regenerative chip with the surface memory and
    two coupled modes (the chip feeds back, so any difference would grow): force, moment,
    spindle angle, displacement, the surface memory, the capped count and the loop's
    state equal (np.array_equal) to the plain per-step test's, for blocks of 1, 5 and 16
    steps, with and without the moment."""
    rng = np.random.default_rng(15)
    fm = ForceModel(flute_segments(shape, 3, helix), TABLE3, steps_per_rev=spr)
    n_s = int(math.ceil(shape.s_max / fm.ds_mm)) + 1
    maps = _random_maps(rng, 8, 360, n_s)
    n_force = np.array([150, 37, 80, 0, 16, 129, 1, 64], np.int64)
    plain = _loop(fm, maps, n_force, 0)
    assert np.abs(plain["force"]).max() > 10.0  # a real cut
    assert np.abs(plain["u"]).max() > 1e-4      # and the modes move
    for block in (1, 5, 16):
        sel = _loop(fm, maps, n_force, block)
        for name in plain:
            assert np.array_equal(plain[name], sel[name]), (block, name)
    no_m = _loop(fm, maps, n_force, 0, with_moment=False)
    sel = _loop(fm, maps, n_force, 16, with_moment=False)
    for name in no_m:
        assert np.array_equal(no_m[name], sel[name]), name


def _visited_cells(seg_row, j0, j1, n_a, n_s, phi0, dphi, n_steps):
    """The slow loop: the kernel's own arithmetic (spindle angle stepped as the loop steps
    it, the length rule's cells) at every step. Returns (short at every step, the set of
    (angle bin, s bin) cells looked up on the map)."""
    from robomill.cutting._force_kernels import C_DTH, C_TH0
    ang_scale = n_a / TWO_PI
    phi = phi0
    cells = set()
    short = True
    for _ in range(n_steps):
        p = (phi % TWO_PI + 0 * dphi) % TWO_PI
        a = seg_row[C_TH0] - p
        if a < 0.0:
            a += TWO_PI
        ua = a * ang_scale
        du = seg_row[C_DTH] * ang_scale
        k = int(ua)
        ub = ua + du
        kb = int(ub) if ub >= 0.0 else int(math.floor(ub))
        if not (kb - k <= 1 and k - kb <= 1 and j1 - j0 <= 1):
            short = False
        for kk in (k, kb):
            for jj in (j0, j1):
                cells.add((kk % n_a, jj))
        phi = (phi % TWO_PI + dphi) % TWO_PI
    return short, cells


@pytest.mark.parametrize("spr", [360, 97, 1000])
def test_classification_against_the_per_step_cells(spr):
    """For random maps, spindle angles (also just below a bin edge and near 2 pi) and
    blocks of 1 to 40 steps: a dropped segment is short at every step and none of the
    cells it looks up holds material (the kernel would skip it before its chip); a known
    one is short and all its cells hold material (within the map: j1 < n_s); the kept
    ones come in table order. And both classes occur (the test is not empty)."""
    rng = np.random.default_rng(16)
    shape = ToolShape(12.0, 2.0, 8.0)
    fm = ForceModel(flute_segments(shape, 4, 35.0), TABLE3, steps_per_rev=spr)
    n_a = 360
    n_s = int(math.ceil(shape.s_max / fm.ds_mm)) + 1
    seg = fm._seg  # noqa: SLF001
    s_bins = np.ascontiguousarray(fm._s_bins(n_s))  # noqa: SLF001
    keep = s_bins[:, 0] >= 0
    seg = np.ascontiguousarray(seg[keep])
    s_bins = np.ascontiguousarray(s_bins[keep])
    dphi = TWO_PI / spr
    pref = np.zeros((n_a + 1, n_s), np.int32)
    sel = np.zeros(len(seg) + 1, np.int64)
    n_drop = n_known = 0
    for trial in range(12):
        mat = _random_maps(rng, 2, n_a, n_s)[trial % 2]
        rows = np.flatnonzero(mat.any(axis=0))
        j_lo, j_hi = (int(rows[0]), int(rows[-1])) if len(rows) else (0, -1)
        map_prefix_counts(mat, pref, j_lo, j_hi)
        phi0 = [rng.uniform(0, TWO_PI), TWO_PI - 1e-13, 5 * dphi - 1e-15,
                rng.uniform(0, TWO_PI)][trial % 4]
        n_steps = int(rng.integers(1, 41))
        classify_segments(seg, s_bins, len(seg), pref, j_lo, j_hi, n_s, phi0, dphi,
                          n_steps, sel)
        n = int(sel[0])
        rows_kept = sel[1:n + 1] >> 1
        known = (sel[1:n + 1] & 1) == 1
        assert np.all(np.diff(rows_kept) > 0)
        kept = dict(zip(rows_kept.tolist(), known.tolist()))
        for i in range(len(seg)):
            j0, j1 = int(s_bins[i, 0]), int(s_bins[i, 1])
            short, cells = _visited_cells(seg[i], j0, j1, n_a, n_s, phi0, dphi, n_steps)
            vals = [bool(mat[k, j]) if j < n_s else False for k, j in cells]
            if i not in kept:
                n_drop += 1
                assert short and not any(vals), (trial, i)
            elif kept[i]:
                n_known += 1
                assert short and all(vals) and j1 < n_s, (trial, i)
    assert n_drop > 100 and n_known > 100
