"""run's long quiet phase, the nominal validation (issue 15, issue 20): its simulations and
machinings report their progress, and reporting changes nothing."""

from __future__ import annotations

import numpy as np

from robomill.process import coefficients_for
from robomill.robot.model import default_robot
from robomill.simulate import SimulationOptions, nominal_check, simulate
from test_simulate_pieces import PLACE, two_cuts


def test_the_nominal_check_reports_every_pass_and_gives_the_same_numbers():
    robot = default_robot()
    tp = two_cuts()
    opts = SimulationOptions(voxel_mm=0.4, steps_per_rev=36)
    a = simulate(tp, PLACE, robot, options=opts).arrays
    comp = {k: a[k] for k in ("tcp_ideal_mm", "tool_axis", "kind", "line", "feed_mm_min",
                              "spindle_rpm", "force_mean_N")}
    comp["tcp_comp_mm"] = a["tcp_ideal_mm"] - a["deflection_mm"]
    coeffs = coefficients_for(tp)
    seen: dict[str, list] = {}
    got = nominal_check(tp, comp, PLACE, robot, coeffs, opts,
                        progress=lambda what, d, n: seen.setdefault(what, []).append((d, n)))
    quiet = nominal_check(tp, comp, PLACE, robot, coeffs, opts)
    assert got[0].to_dict() == quiet[0].to_dict()
    assert [w.to_dict() for w in got[1] + got[2]] == [w.to_dict() for w in quiet[1] + quiet[2]]
    assert list(seen) == ["pass 1", "pass 2, uncompensated", "pass 2, compensated",
                          "walls, stock 1 of 1 (uncompensated)",
                          "walls, stock 1 of 1 (compensated)"]
    # with the job's own simulation as pass 1 (the compensation's deflection): two
    # simulations, and the ideal stock machined once for both programs' walls
    seen.clear()
    nominal_check(tp, comp | {"deflection_mm": a["deflection_mm"]}, PLACE, robot, coeffs, opts,
                  model_pass=True,
                  progress=lambda what, d, n: seen.setdefault(what, []).append((d, n)))
    assert list(seen) == ["pass 2, uncompensated", "pass 2, compensated",
                          "walls, the ideal stock", "walls, stock 1 of 1 (uncompensated)",
                          "walls, stock 1 of 1 (compensated)"]
    for what, calls in seen.items():
        done = [d for d, _ in calls]
        assert done == sorted(done) and len({n for _, n in calls}) == 1, what
        assert np.isclose(done[-1], calls[-1][1]), what


def test_the_walls_stock_is_the_voxels_machine_toolpath_leaves(monkeypatch):
    """cut_stock (the sweep removal alone, in blocks, one sweep per move that does not turn
    the axis) leaves exactly the voxels that machine_toolpath (removal and engagement maps,
    in half-voxel volume steps) leaves, at two voxel sizes."""
    from robomill.process import resolve_cutters, stock_grid
    from robomill.process import process, remove_steps
    from robomill.simulate.simulation import move_pieces
    from robomill.simulate.validation import cut_stock
    from robomill.stock import EngagementConfig
    monkeypatch.setattr(process, "REMOVE_ROWS", 8)  # several blocks of whole-move sweeps
    from robomill.stock import machine_toolpath
    tp = two_cuts()
    shape = resolve_cutters(tp).shapes[0]
    for voxel in (0.4, 0.25):
        a, b, c = stock_grid(tp, voxel), stock_grid(tp, voxel), stock_grid(tp, voxel)
        mach = machine_toolpath(a, tp, [shape])
        calls = []
        cut_stock(b, tp, shape, progress=lambda d, n: calls.append((d, n)))
        assert a.removed_voxels == b.removed_voxels > 0
        np.testing.assert_array_equal(a.to_dense(), b.to_dense())
        assert len(calls) > 2 and calls[-1][0] == calls[-1][1]
        # planned in pieces of moves (~40 volume steps each): the same voxels
        d, calls = stock_grid(tp, voxel), []
        cut_stock(d, tp, shape, progress=lambda d_, n: calls.append((d_, n)), piece_steps=40)
        assert len(move_pieces(tp, EngagementConfig().step_mm(voxel), shape.flute_length_mm,
                               40)) > 3
        np.testing.assert_array_equal(a.to_dense(), d.to_dense())
        done = [x for x, _ in calls]
        assert done == sorted(done) and np.isclose(done[-1], calls[-1][1])
        # per step (design's shank check): machine_toolpath's removed volumes exactly
        np.testing.assert_array_equal(remove_steps(c, shape, mach.steps),
                                      mach.stats.removed_mm3)


def test_one_sweep_per_translation_removes_what_the_volume_steps_remove():
    """The walls' stock swept once per move (cut_stock's default) against the same path in
    half-voxel volume steps (whole_translations=False, the simulation's steps): a path of
    0.3 mm points pushed off its line by a deflection-like noise of up to 0.05 mm in x, y
    and z (as the validation's actual paths are), a tilted constant axis, and a move that
    turns the axis (stepped either way). The sweep of a convex piece along a segment is
    exact (robomill/stock/_voxel_kernels.py), so the union of the short sweeps is the long
    one; the voxel centres could only differ where one lies on the envelope to round-off:
    none does here (the samples' walls stocks are identical too, docs/performance.md)."""
    import dataclasses

    from robomill.process import resolve_cutters, stock_grid
    from robomill.simulate.validation import cut_stock
    from robomill.toolpath import KIND_FEED
    tp = two_cuts()
    shape = resolve_cutters(tp).shapes[0]
    rng = np.random.default_rng(7)
    p = tp.position_mm
    # 0.3 mm points along the polyline, then the noise
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1], 0.3)
    pts = np.stack([np.interp(t, s, p[:, k]) for k in range(3)], axis=1)
    pts[1:] += rng.uniform(-0.05, 0.05, (len(pts) - 1, 3))
    n = len(pts)
    ax = np.tile([0.0, 0.2, 1.0], (n, 1)) / np.hypot(0.2, 1.0)
    ax[n // 2:] = [0.0, 0.0, 1.0]  # one move turns the axis by 11 degrees
    kinds = np.full(n, KIND_FEED, tp.kind.dtype)
    kinds[0] = tp.kind[0]
    f = float(np.nanmax(tp.feed_mm_min))
    tq = dataclasses.replace(
        tp, position_mm=pts, tool_axis=ax, kind=kinds, feed_mm_min=np.full(n, f),
        spindle_rpm=np.full(n, tp.spindle_rpm[-1]),
        spindle_dir=np.full(n, tp.spindle_dir[-1], tp.spindle_dir.dtype),
        tool_index=np.zeros(n, tp.tool_index.dtype), line=np.arange(1, n + 1, dtype=np.int32),
        origin=np.zeros(n, tp.origin.dtype))
    for voxel in (0.3, 0.2):
        whole, stepped = stock_grid(tq, voxel), stock_grid(tq, voxel)
        cut_stock(whole, tq, shape)
        cut_stock(stepped, tq, shape, whole_translations=False)
        assert stepped.removed_voxels > 0
        np.testing.assert_array_equal(whole.to_dense(), stepped.to_dense())
