"""The shared process-force function: mean wrench of a straight full slot machined out of a
voxel stock against MODEL.md's closed form (straight flutes) and the independent continuous
sum of eq. 10 (helical flutes, tests/test_forces.py), removed volume against the analytic
slot volume, MRR, and the samples that do not cut."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robomill.errors import InputError
from robomill.process.process import apply_design, mean_wrenches_along_path, step_path_s
from robomill.stock.engagement import plan_steps
from robomill.sampling import sample_path
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START, Stock, StockBox, Tool, Toolpath
from test_forces import TABLE3, closed_form_slot, continuous_reference

FEED = 1274.4  # 5310 1/min, 3 flutes, f_z = 0.08 mm
RPM = 5310.0
TOP = 20.0


def slot_path(ap: float, y_end: float, *, helix: float = 45.0, flutes: int = 3,
              rapid_in: bool = False, feed: float = FEED) -> Toolpath:
    pts = [[30.0, -10.0, TOP - ap], [30.0, y_end, TOP - ap]]
    kinds = [KIND_START, KIND_FEED]
    if rapid_in:
        pts = [[30.0, -10.0, 40.0]] + pts
        kinds = [KIND_START, KIND_RAPID, KIND_FEED]
    P = np.array(pts)
    n = len(P)
    fe = np.where(np.array(kinds) == KIND_FEED, feed, np.nan)
    return Toolpath(P, np.tile([0.0, 0.0, 1.0], (n, 1)), np.array(kinds, np.int8), fe,
                    np.full(n, RPM), np.ones(n, np.int8), np.zeros(n, np.int32),
                    np.arange(1, n + 1, dtype=np.int32), np.zeros(n, np.int8),
                    tools=(Tool(1, 12.0, 0.0, 30.0, flutes=flutes, helix_deg=helix),),
                    stock=Stock((StockBox((0.0, 0.0, 0.0), (60.0, 60.0, TOP)),)))


def test_full_slot_matches_the_helical_reference_and_the_slot_volume():
    ap = 6.0
    tp = slot_path(ap, 6.0, rapid_in=True)
    s = sample_path(tp, 2.0)
    r = mean_wrenches_along_path(tp, s, voxel_mm=0.1)
    phis = (np.arange(360) + 0.5) * 2 * math.pi / 360
    ref = continuous_reference(6.0, 3, 45.0, ap, 0.08, 0.0, math.pi, phis, TABLE3).mean(axis=0)
    # samples with the tool's front half in the stock (centre at y >= 0): a full slot
    full = (s.kind == KIND_FEED) & (s.position_mm[:, 1] >= 0.0)
    assert full.sum() >= 3
    # tests/test_forces.py holds the kernel to 0.1 % of this reference on an analytic map;
    # here the map comes from voxels: the depth 6 mm is a whole number of s bins and of
    # voxels, the slot's sides are at the bin centres' +-90 deg; measured 4e-6 relative.
    np.testing.assert_allclose(r.force_N[full], np.tile(ref, (full.sum(), 1)),
                               rtol=1e-3, atol=1e-3 * np.abs(ref).max())
    assert np.all(r.cutting[full])
    np.testing.assert_allclose(r.ap_mm[full], ap, atol=1e-9)
    np.testing.assert_allclose(r.ae_mm[full], 12.0, atol=0.2)
    # MRR = a_e a_p v_f in the full slot, averaged over 1 mm of path
    np.testing.assert_allclose(r.mrr_mm3_s[full], 12.0 * ap * FEED / 60.0, rtol=0.01)
    # removed: the slot from y = 0 to y_end plus the half disc at its end (the tool
    # starts outside); the voxel centre rule puts each face within half a voxel, so the
    # count can differ by about (surface area) * h / 2
    vol = 12.0 * ap * 6.0 + 0.5 * math.pi * 36.0 * ap
    area = 2 * 6.0 * ap + math.pi * 6.0 * ap + 12.0 * 6.0 + 0.5 * math.pi * 36.0
    assert abs(r.removed_volume_mm3 - vol) < 0.05 * area
    assert r.rapid_removed_mm3 == 0.0
    # the start and the rapid do not cut
    assert not r.cutting[s.kind != KIND_FEED].any()
    np.testing.assert_array_equal(r.force_N[s.kind != KIND_FEED], 0.0)
    # moment about the tip: the mean torque about z of a helical slot, -(sum r x dF)_z,
    # is what the spindle supplies; its sign is positive for M03 (docs/forces.md)
    assert np.all(r.moment_Nmm[full, 2] > 0)


def test_straight_flutes_match_the_closed_form_of_model_md():
    ap = 3.0
    tp = slot_path(ap, 3.0, helix=0.0)
    s = sample_path(tp, 1.0)
    r = mean_wrenches_along_path(tp, s, voxel_mm=0.1)
    full = (s.kind == KIND_FEED) & (s.position_mm[:, 1] >= 0.0)
    expected = closed_form_slot(3, ap, 0.08, TABLE3)
    # the straight flute sits on a whole-degree bin edge every 120 deg; the force kernel's
    # bin-edge test allows 1 % for that (tests/test_forces.py)
    np.testing.assert_allclose(r.force_N[full], np.tile(expected, (full.sum(), 1)), rtol=0.01)


def straight_slot_wrench(N, R, ap, fz, c, n_phi=3600):
    """Mean force and moment about the tip of straight flutes in a full slot fed +y, summed
    directly: a flute at angle th (0 <= th < pi engaged, chip fz sin th) carries per unit
    height dF = t (k_te + k_tc h) + d (k_de + k_dc h) + n (k_ne + k_nc h) with t = z,
    d = (cos th, sin th, 0), n = d x t; it acts at r = (R cos th, R sin th, z), z in [0, ap],
    so the moment per flute is (R cos th, R sin th, ap/2) x dF * ap."""
    F = np.zeros(3)
    M = np.zeros(3)
    for phi in (np.arange(n_phi) + 0.5) * 2 * math.pi / n_phi:
        for j in range(N):
            th = (2 * math.pi * j / N - phi) % (2 * math.pi)
            if th >= math.pi:
                continue
            h = fz * math.sin(th)
            t = np.array([0.0, 0.0, 1.0])
            d = np.array([math.cos(th), math.sin(th), 0.0])
            n = np.cross(d, t)
            dF = (t * (c.k_te + c.k_tc * h) + d * (c.k_de + c.k_dc * h)
                  + n * (c.k_ne + c.k_nc * h)) * ap
            F += dF
            M += np.cross([R * math.cos(th), R * math.sin(th), ap / 2], dF)
    return F / n_phi, M / n_phi


def test_moment_about_the_tip_of_a_straight_flute_slot():
    ap = 3.0
    tp = slot_path(ap, 3.0, helix=0.0)
    s = sample_path(tp, 1.0)
    r = mean_wrenches_along_path(tp, s, voxel_mm=0.1)
    full = (s.kind == KIND_FEED) & (s.position_mm[:, 1] >= 0.0)
    F_ref, M_ref = straight_slot_wrench(3, 6.0, ap, 0.08, TABLE3)
    np.testing.assert_allclose(F_ref, closed_form_slot(3, ap, 0.08, TABLE3), rtol=1e-4)
    # as for the force: 1 % for the flutes on whole-degree bin edges
    np.testing.assert_allclose(r.moment_Nmm[full], np.tile(M_ref, (full.sum(), 1)),
                               rtol=0.01, atol=0.01 * np.abs(M_ref).max())


def test_designed_feed_scales_the_chip():
    """Doubling the feed at the same speed doubles f_z: the closed form's cutting part."""
    ap = 3.0
    tp = slot_path(ap, 3.0, helix=0.0)
    s = sample_path(tp, 1.0)
    r = mean_wrenches_along_path(tp, s, voxel_mm=0.1, feed_mm_min=2 * FEED)
    full = (s.kind == KIND_FEED) & (s.position_mm[:, 1] >= 0.0)
    np.testing.assert_allclose(r.force_N[full][0], closed_form_slot(3, ap, 0.16, TABLE3),
                               rtol=0.01)


def test_apply_design_and_step_lengths():
    tp = slot_path(2.0, 5.0, rapid_in=True)
    d = apply_design(tp, spindle_rpm=8000.0, feed_mm_min=900.0)
    assert np.all(d.spindle_rpm == 8000.0)
    # each feed move keeps its own feed per tooth: the feed scales with the speed
    assert np.isnan(d.feed_mm_min[1])
    assert d.feed_mm_min[2] == pytest.approx(tp.feed_mm_min[2] * 8000.0 / tp.spindle_rpm[2])
    # without a speed, the design's feed goes to every feed move
    assert apply_design(tp, feed_mm_min=900.0).feed_mm_min[2] == 900.0
    steps = plan_steps(d, 0.05, [30.0])
    ss = step_path_s(d, steps)
    assert np.all(np.diff(ss) > 0)
    assert ss[-1] == pytest.approx(d.path_s_mm()[-1])
    with pytest.raises(InputError):
        apply_design(tp, spindle_rpm=-1.0)


def test_a_program_without_stock_or_cutter_is_bad_input():
    tp = slot_path(2.0, 5.0)
    import dataclasses
    with pytest.raises(InputError, match="no stock"):
        mean_wrenches_along_path(dataclasses.replace(tp, stock=None), sample_path(tp, 1.0))
    with pytest.raises(InputError, match="no cutter"):
        mean_wrenches_along_path(dataclasses.replace(tp, tools=()), sample_path(tp, 1.0))


def _maps_at_every_step(g, shape, steps, a, b, used, cfg, removed, progress):
    """The slow twin of process._maps_where_used: run_steps over all of steps[a:b] (the
    engagement map of every volume step), as mean_wrenches_along_path did before."""
    from robomill.stock import run_steps
    for ch in run_steps(g, shape, steps.select(slice(a, b)), cfg):
        k0 = a + ch.first
        removed[k0:k0 + ch.material.shape[0]] = ch.stats.removed_mm3
        yield k0, ch


@pytest.mark.parametrize("job,voxel_mm,stepping", [
    ("stairway", 0.1, "samples"), ("stairway", 0.1, "volume"), ("fiveaxis", 0.5, "samples"),
    pytest.param("fiveaxis", 0.5, "volume", marks=pytest.mark.slow)])
def test_mean_wrenches_with_maps_only_where_used(monkeypatch, job, voxel_mm, stepping):
    """mean_wrenches_along_path takes the engagement maps only at the volume steps that
    give a sample's forces and removes the others without maps (issue 15: on the 5-axis
    sample ~100 of 10 587 steps are used; the maps of the rest were half of placement's
    process forces): every output bit for bit that of the maps at every step, on a
    3-axis and a 5-axis sample, both steppings."""
    import dataclasses
    from pathlib import Path

    from robomill.apt import read_apt
    from robomill.process import process as pp

    apt = Path(__file__).resolve().parent.parent / "samples" / "apt" / f"{job}.apt"
    tp = read_apt(apt)
    s = sample_path(tp, 10.0, kinds=(KIND_RAPID, KIND_FEED))
    kw = dict(voxel_mm=voxel_mm, base_dir=apt.parent, stepping=stepping)
    calls = []
    fast = pp._maps_where_used

    def counted(*a, **k):
        for k0, ch in fast(*a, **k):
            calls.append(ch.material.shape[0])
            yield k0, ch

    monkeypatch.setattr(pp, "_maps_where_used", counted)
    got = pp.mean_wrenches_along_path(tp, s, **kw)
    monkeypatch.setattr(pp, "_maps_where_used", _maps_at_every_step)
    ref = pp.mean_wrenches_along_path(tp, s, **kw)
    for f in dataclasses.fields(ref):
        x, y = getattr(ref, f.name), getattr(got, f.name)
        if isinstance(x, np.ndarray):
            assert x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name
    assert got.cutting.any()
    assert 0 < sum(calls) <= len(np.unique(got.step[got.step >= 0]))
