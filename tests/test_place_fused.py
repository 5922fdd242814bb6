"""The fused placement evaluation (``_kernels.evaluate_placement``, issue 15's fixed costs)
against the numpy code it replaced, bit for bit.

``PlacementProblem.evaluate`` used to compose the per-pose kernel with numpy: the workspace
excess of the stock's corners, the stock's overlap with the fixed boxes, the boxes in the
base frame and the reductions (the violation's mean, the mean and max deflection over the
cutting poses). The kernel now does all of it in one call; ``_numpy_evaluate`` below is that
former code, kept here as the slow twin. The comparison is exact (``tobytes`` equality,
NaN included): the kernel takes the matrix products from numpy and sums in numpy's pairwise
order, so there is no rounding difference to allow for, and placement.json depends on the
annealing's trajectory, which any change of the energy's last bit could alter.
"""

import math

import numpy as np
import pytest

from robomill.apt.reader import read_apt
from robomill.cell.cell import load_cell
from robomill.place import _kernels as K
from robomill.place import placement as pl
from robomill.robot import _alpha_cos_sin, _chain, _chain_cs
from robomill.robot.model import default_robot

from test_place import STAIRWAY, _wrenches


@pytest.fixture(scope="module")
def problem():
    tp = read_apt(STAIRWAY)
    opts = pl.PlacementOptions(step_mm=25.0, fine_step_mm=5.0)
    return pl.build_problem(default_robot(150.0), load_cell(), tp, _wrenches(tp), opts)


def _numpy_evaluate(p, v, st, P, exact):
    """The former ``PlacementProblem.evaluate`` for one status (numpy around the per-pose
    kernel): (objective, max, violation, workspace excess, overlap, PoseEvaluation)."""
    T = p.world_T_workpiece(v)
    ws = p.workspace_excess_mm(v, T)
    ov, _ = p.stock_overlap_mm(v, T)
    pe = p.evaluate_poses(v, st, P, exact=exact, T=T)
    viol = float(pe.violation.sum()) / max(1, len(P)) + ws / 10.0 + ov / 10.0
    cut = P.cut != 0
    reach = not np.any(pe.code & K.CODE_UNREACHABLE)
    if cut.any() and reach:
        f, fmax = float(pe.deflection_mm[cut].mean()), float(pe.deflection_mm[cut].max())
    elif reach:
        f, fmax = 0.0, 0.0
    else:
        f, fmax = math.inf, math.inf
    return f, fmax, viol, ws, ov, pe


def _same(a, b) -> bool:
    return np.asarray(a).tobytes() == np.asarray(b).tobytes()


def _placements(p, n, seed):
    """Random placements over the whole box (mostly infeasible: out of reach, the stock
    outside the workspace or in the table) and near the default (mostly feasible)."""
    rng = np.random.default_rng(seed)
    d = p.v_from_default()
    out = [d]
    out += [p.lo + rng.random(5) * (p.hi - p.lo) for _ in range(n)]
    out += [d + rng.normal(size=5) * [60.0, 60.0, 40.0, 0.4, 0.4] for _ in range(n)]
    return out


def test_evaluate_is_the_former_numpy_evaluation_bit_for_bit(problem):
    p = problem
    fields = [f for f in pl.PoseEvaluation.__dataclass_fields__ if f != "status"]
    kinds = {"feasible": 0, "unreachable": 0, "workspace": 0}
    for k, v in enumerate(_placements(p, 60, 11)):
        for st in p.options.statuses:
            for exact, P in ((False, p.poses), (True, p.poses), (True, p.fine_poses)):
                if P is p.fine_poses and k % 5:
                    continue
                e = p.evaluate(v, st, P, exact=exact)
                f, fmax, viol, ws, ov, pe = _numpy_evaluate(p, v, st, P, exact)
                assert _same(e.objective_mm, f) and _same(e.max_deflection_mm, fmax)
                assert _same(e.violation, viol)
                assert _same(e.workspace_excess_mm, ws) and _same(e.stock_overlap_mm, ov)
                for name in fields:
                    assert _same(getattr(e.poses, name), getattr(pe, name)), name
                # the annealing's energy is the same pair of numbers
                assert _same(p.objective_violation(v, st, P, exact=exact), (f, viol))
                kinds["feasible"] += e.feasible
                kinds["unreachable"] += math.isinf(f)
                kinds["workspace"] += ws > 0
    # the placements exercise every branch of the reductions
    assert all(n > 5 for n in kinds.values()), kinds


def test_pairwise_sum_is_numpy_sum_bit_for_bit():
    rng = np.random.default_rng(4)
    sizes = list(range(0, 300)) + [1000, 1023, 4097, 57_864]
    for n in sizes:
        a = rng.normal(size=n) * 10.0 ** rng.integers(-6, 6, size=n)
        assert _same(K._pairwise_sum(a, 0, n), np.sum(a)), n
        if n > 3:  # a slice that starts inside the array
            assert _same(K._pairwise_sum(a, 3, n - 3), np.sum(a[3:])), n


def test_chain_with_given_cos_sin_and_fewer_frames_is_the_chain():
    """``_chain_cs`` with precomputed cos, sin of alpha: the same frames as ``_chain`` bit
    for bit; with 5 frames the first five are those and the rest untouched."""
    robot = default_robot(150.0)
    k = robot.description.kernel_arrays()
    alpha, xyz, qidx, qsign = k["alpha"], k["xyz"], k["qidx"], k["qsign"]
    tcp = np.ascontiguousarray(robot.tcp_offset_mm, dtype=np.float64)
    ca, sa = np.empty(8), np.empty(8)
    _alpha_cos_sin(alpha, ca, sa)
    assert _same(ca, np.array([math.cos(a) for a in alpha]))
    rng = np.random.default_rng(8)
    for q in rng.uniform(-3.0, 3.0, size=(50, 6)):
        R0, p0 = np.empty((9, 3, 3)), np.empty((9, 3))
        _chain(q, alpha, xyz, qidx, qsign, tcp, R0, p0)
        R1, p1 = np.full((9, 3, 3), 7.0), np.full((9, 3), 7.0)
        _chain_cs(q, ca, sa, xyz, qidx, qsign, tcp, R1, p1, 8)
        assert _same(R0, R1) and _same(p0, p1)
        R1[:], p1[:] = 7.0, 7.0
        _chain_cs(q, ca, sa, xyz, qidx, qsign, tcp, R1, p1, 5)
        assert _same(R0[:5], R1[:5]) and _same(p0[:5], p1[:5])
        assert np.all(R1[5:] == 7.0) and np.all(p1[5:] == 7.0)


def test_the_broad_phase_keeps_every_violation(problem):
    """The base-frame ball test skips only capsule/box pairs that are certainly clear: with
    the bands off, the optimisation's evaluation (which skips clear pairs) and the exact one
    (which computes the smallest clearance of every pose) give the same codes and graded
    violations; where the exact clearance is short, the other has found the same pair."""
    p = pl.with_options(problem, band_deg=0.0, band_mm=0.0)
    n_coll = 0
    for v in _placements(p, 80, 12):
        for st in p.options.statuses:
            a = p.evaluate(v, st)
            b = p.evaluate(v, st, exact=True)
            assert _same(a.poses.code, b.poses.code) and _same(a.poses.violation,
                                                               b.poses.violation)
            short = b.poses.clearance_mm < 0
            n_coll += int(short.sum())
            assert _same(a.poses.clearance_mm[short], b.poses.clearance_mm[short])
            assert _same(a.poses.clearance_capsule[short], b.poses.clearance_capsule[short])
    assert n_coll > 20


def test_objective_map_marks_what_evaluate_finds(problem):
    """The map (placement.png) from the annealing's energy: unreachable where a pose is out
    of reach, infeasible where anything else is violated, the objective where finite, as
    the full evaluation of every cell says."""
    p = problem
    d = p.v_from_default()
    m = pl.objective_map(p, d, 2, 7, 6)
    n = {"unreach": 0, "infeas": 0, "ok": 0}
    for j, y in enumerate(m["y_mm"]):
        for i, x in enumerate(m["x_mm"]):
            e = p.evaluate(np.array([x, y, d[2], d[3], d[4]]), 2)
            unreach = bool(np.any(e.poses.code & K.CODE_UNREACHABLE))
            assert m["unreachable"][j, i] == unreach
            assert m["infeasible"][j, i] == (not unreach and not e.feasible)
            f = m["mean_deflection_mm"][j, i]
            assert (_same(f, e.objective_mm) if math.isfinite(e.objective_mm)
                    else math.isnan(f))
            n["unreach" if unreach else "infeas" if not e.feasible else "ok"] += 1
    assert n["ok"] > 0 and n["infeas"] + n["unreach"] > 0, n
