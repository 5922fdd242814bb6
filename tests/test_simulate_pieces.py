"""The program simulated in pieces of moves (issue 15, memory that does not grow with the
job): the plan of the volume steps, their time base and the modal models are made for one
piece at a time, the stock, the modal state, the regeneration buffer, the run of force time
steps and the statistics carried over. Every output must be the same number as from the
whole program in one piece: asserted bit for bit (the same floating-point operations in the
same order; nothing is re-associated)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robomill.robot.model import default_robot
from robomill.simulate import simulation as sim
from robomill.simulate.simulation import (Placement, SimulationOptions, force_step_counts,
    move_pieces, simulate)
from robomill.toolpath import KIND_FEED, KIND_RAPID
from test_process import slot_path

W = np.eye(4)
W[:3, 3] = [1400.0, -50.0, 500.0]
PLACE = Placement(W, 0.0)


@pytest.fixture(scope="module")
def robot():
    return default_robot()


def two_cuts():
    """A slot in 1 mm moves (a run of force time steps over many moves), out of the stock,
    a rapid back, a shallower second slot: volume steps in several runs and gaps."""
    tp = slot_path(5.0, 3.0)
    p0, p1 = tp.position_mm[0], tp.position_mm[-1]
    ys = np.arange(p0[1] + 1.0, p1[1] + 1e-9, 1.0)
    first = [[p0[0], y, p0[2]] for y in ys]
    extra = [[p1[0], p1[1], 40.0], [p0[0] + 14.0, p0[1], 40.0],
             [p0[0] + 14.0, p0[1], p1[2] + 2.0]]
    second = [[p0[0] + 14.0, y, p1[2] + 2.0] for y in ys]
    pts = np.array([p0, *first, *extra, *second])
    kinds = [tp.kind[0]] + [KIND_FEED] * len(first) + [KIND_RAPID, KIND_RAPID, KIND_FEED] \
        + [KIND_FEED] * len(second)
    n = len(pts)
    f = float(tp.feed_mm_min[-1])
    return dataclasses.replace(
        tp, position_mm=pts, tool_axis=np.tile(tp.tool_axis[0], (n, 1)),
        kind=np.array(kinds, tp.kind.dtype),
        feed_mm_min=np.where(np.array(kinds) == KIND_FEED, f, np.nan),
        spindle_rpm=np.full(n, tp.spindle_rpm[-1]),
        spindle_dir=np.full(n, tp.spindle_dir[-1], tp.spindle_dir.dtype),
        tool_index=np.zeros(n, tp.tool_index.dtype), line=np.arange(1, n + 1, dtype=np.int32),
        origin=np.zeros(n, tp.origin.dtype))


def _same(r1, r2):
    a1, a2 = r1.arrays, r2.arrays
    assert sorted(a1) == sorted(a2)
    for k in a1:
        assert a1[k].dtype == a2[k].dtype and a1[k].shape == a2[k].shape, k
        assert np.array_equal(a1[k], a2[k], equal_nan=True), k
    assert r1.summary == r2.summary
    assert r1.warnings == r2.warnings
    assert r1.grid.removed_voxels == r2.grid.removed_voxels


@pytest.mark.parametrize("dynamics", [True, False])
def test_pieces_give_the_whole_programs_numbers_bit_for_bit(robot, dynamics, monkeypatch):
    # a short excerpt, so that the first engagement's trimmed tail is exercised too
    monkeypatch.setattr(sim, "EXCERPT_STEPS", 3000)
    tp = two_cuts()
    opts = SimulationOptions(dynamics=dynamics, modal_update_mm=1.0)
    step = 0.05
    pieces = move_pieces(tp, step, 30.0, 60)
    assert len(pieces) >= 5   # pieces that begin inside a run of force time steps
    assert pieces[0][0] == 1 and pieces[-1][1] == len(tp)
    assert all(b == a2 for (_, b), (a2, _) in zip(pieces[:-1], pieces[1:]))
    whole = simulate(tp, PLACE, robot, options=opts, time_series=True, piece_steps=None)
    monkeypatch.setattr(sim, "SAMPLE_BLOCK", 7)  # the per-sample 6 x 6 products in blocks too
    parts = simulate(tp, PLACE, robot, options=opts, time_series=True, piece_steps=60)
    _same(whole, parts)
    a = whole.arrays
    assert whole.summary["volume_steps"] > 3 * 60 and a["force_mean_N"].any()
    if dynamics:
        assert whole.summary["modal_models"] > len(pieces) // 2
    # the excerpt: the first and the last 3000 steps of the first engagement
    g = a["engagement_step"]
    assert len(g) == 6000 and np.all(np.diff(g) > 0)
    np.testing.assert_array_equal(a["engagement_time_s"], a["time_s"][g])
    assert g[0] == int(np.flatnonzero(np.linalg.norm(a["force_N"], axis=1) > 0)[0])


def test_chunks_do_not_change_the_excerpt(robot, monkeypatch):
    """The first engagement's end and its kept steps do not depend on where the chunks of
    volume steps begin (a piece starts its own chunks)."""
    monkeypatch.setattr(sim, "EXCERPT_STEPS", 2000)
    tp = two_cuts()
    opts = SimulationOptions(dynamics=False)
    ref = simulate(tp, PLACE, robot, options=opts, piece_steps=None)
    monkeypatch.setattr(sim, "CHUNK_STEPS", 37)
    other = simulate(tp, PLACE, robot, options=opts, piece_steps=None)
    _same(ref, other)


def test_force_step_counts_carried_over_a_split_equal_the_whole():
    """Random runs (active or not, two step lengths) split at every index: the counts, run
    starts, first indices and gaps of the two halves equal those of the whole."""
    rng = np.random.default_rng(3)
    K = 60
    dt = rng.uniform(0.01, 0.05, K)
    t_end = np.cumsum(dt)
    t_start = t_end - dt
    active = rng.random(K) > 0.25
    dtf = np.where(active, np.where(rng.random(K) > 0.8, 0.007, 0.003), 0.0)
    dtf[10:20] = np.where(active[10:20], 0.003, 0.0)
    whole = force_step_counts(t_start, t_end, dtf, active)
    assert whole[0].sum() > 0
    for cut in range(K + 1):
        runs = sim._Runs()
        a = force_step_counts(t_start[:cut], t_end[:cut], dtf[:cut], active[:cut], runs)
        b = force_step_counts(t_start[cut:], t_end[cut:], dtf[cut:], active[cut:], runs)
        for w, x, y in zip(whole, a, b):
            np.testing.assert_array_equal(w, np.r_[x, y])


def test_compliance_of_a_subset_and_the_blockwise_model_choice_equal_the_whole(robot):
    """C(q) is no longer held for all samples through the loop: the kernel's C of any
    subset of poses is the whole batch's rows bit for bit, and the modal models chosen from
    C asked a few candidates at a time are the ones chosen from all of C."""
    from robomill.simulate.simulation import update_samples
    rng = np.random.default_rng(7)
    lo, hi = robot.axes_min_rad, robot.axes_max_rad
    axes = lo + (hi - lo) * (0.25 + 0.5 * rng.random((300, 6)))
    axes = np.cumsum(np.r_[axes[:1], 0.004 * rng.standard_normal((299, 6))], axis=0)
    q = robot.q_from_axes(axes)
    C = robot.compliance_batch(q)
    idx = rng.permutation(300)[:77]
    np.testing.assert_array_equal(robot.compliance_batch(q[idx]), C[idx])
    s = np.cumsum(rng.uniform(0.1, 0.5, 300))
    cand = np.flatnonzero(rng.random(300) > 0.1)
    want = update_samples(C, s, cand, 5.0, 0.02)
    got = update_samples(lambda i: robot.compliance_batch(q[i]), s, cand, 5.0, 0.02, block=9)
    assert len(want) > 5
    np.testing.assert_array_equal(got, want)


def test_only_the_asked_arrays_are_made_with_the_same_numbers(robot, monkeypatch):
    """``simulate(..., arrays=...)`` (the validation's simulations): only those arrays, the
    same numbers as the whole artefact's, the same summary; C(q) then made per block
    (SAMPLE_BLOCK 7 here) gives the same static deflection bit for bit."""
    tp = two_cuts()
    opts = SimulationOptions(modal_update_mm=1.0)
    whole = simulate(tp, PLACE, robot, options=opts)
    monkeypatch.setattr(sim, "SAMPLE_BLOCK", 7)
    keep = ("move_index", "deflection_mm", "deflection_static_mm")
    some = simulate(tp, PLACE, robot, options=opts, arrays=keep)
    assert tuple(some.arrays) == keep
    for k in keep:
        assert np.array_equal(some.arrays[k], whole.arrays[k]), k
    assert some.summary == whole.summary and some.warnings == whole.warnings
    assert np.abs(whole.arrays["deflection_static_mm"]).max() > 1e-4  # a real deflection
    with pytest.raises(ValueError, match="no per-sample simulation array"):
        simulate(tp, PLACE, robot, options=opts, arrays=("force_N",))
    with pytest.raises(ValueError, match="cell_world_T_base"):  # PLACE is not in a cell
        simulate(tp, PLACE, robot, options=opts, arrays=("cell_world_T_base",))


def test_the_asked_arrays_name_every_array_of_the_artefact(robot):
    """SAMPLE_ARRAYS is simulation.npz's per-sample set: the whole artefact is it plus the
    per-revolution statistics and the first engagement."""
    tp = two_cuts()
    whole = simulate(tp, PLACE, robot, options=SimulationOptions(dynamics=False))
    rest = set(whole.arrays) - set(sim.SAMPLE_ARRAYS)
    assert set(sim.SAMPLE_ARRAYS) <= set(whole.arrays)
    assert all(k.startswith(("revolution_", "engagement_", "first_engagement")) for k in rest)


def test_a_piece_of_no_volume_steps_is_refused():
    """move_pieces with fewer than one volume step a piece would never end: refused."""
    tp = two_cuts()
    for bad in (0, -3, 0.5):
        with pytest.raises(ValueError, match="volume steps per piece"):
            move_pieces(tp, 0.05, 30.0, bad)
    assert move_pieces(tp, 0.05, 30.0, 1)[-1][1] == len(tp)
