import numpy as np
import pytest

from robomill.cutting.materials import get_material
from robomill.robot.model import build_robot
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START
from robomill.simulate.model_error import ModelError, true_robots
from robomill.simulate.validation import (cut_errors, cut_runs, perturbed_coefficients,
    program_toolpath, summarise, Trial)


def test_perturbations_are_seeded_and_bounded():
    robot = build_robot(None, 150.0)
    only = ModelError.stiffness_only(0.2)
    a, a_kin = true_robots(robot, np.random.default_rng(3), only)
    b, _ = true_robots(robot, np.random.default_rng(3), only)
    ka, k0 = np.array(a.stiffness_Nmm_per_rad), np.array(robot.stiffness_Nmm_per_rad)
    np.testing.assert_array_equal(ka, np.array(b.stiffness_Nmm_per_rad))
    r = ka / k0
    assert np.all((r >= 0.8) & (r <= 1.2)) and np.std(r) > 0.05
    # the perturbed robot's compliance differs, its kinematics do not
    q = robot.q_from_axes(np.radians([0, -90, 90, 0, 30, 0]))
    np.testing.assert_allclose(a.fk(q), robot.fk(q), atol=1e-12)
    np.testing.assert_allclose(a_kin.fk(q), robot.fk(q), atol=1e-12)
    assert not np.allclose(a.compliance(q), robot.compliance(q))
    c0 = get_material().coefficients
    c = perturbed_coefficients(c0, np.random.default_rng(1), 0.1)
    s = c.as_array() / c0.as_array()
    assert np.all((s >= 0.9) & (s <= 1.1))


def test_cut_errors_split_a_known_error_into_across_and_depth():
    # a cut along +y with the tool along +z; an error of (0.3, 0, -0.4) mm everywhere:
    # across the feed (z x y = -x) it is -0.3, along the axis -0.4, |e| = 0.5
    n = 50
    p = np.column_stack([np.zeros(n), np.linspace(0, 49 * 0.3, n), np.zeros(n)])
    ax = np.tile([0.0, 0, 1], (n, 1))
    e = np.tile([0.3, 0.0, -0.4], (n, 1))
    line = np.full(n, 7)
    (c,) = cut_errors(e, p, ax, [np.arange(n)], line)
    assert c.max_mm == pytest.approx(0.5) and c.rms_mm == pytest.approx(0.5)
    assert c.max_across_mm == pytest.approx(0.3) and c.rms_across_mm == pytest.approx(0.3)
    assert c.max_depth_mm == pytest.approx(0.4)
    assert c.length_mm == pytest.approx(49 * 0.3) and c.first_line == 7


def test_cut_runs_are_the_engaged_feed_stretches():
    kind = np.array([KIND_START] + [KIND_FEED] * 9 + [KIND_RAPID] * 2 + [KIND_FEED] * 4)
    F = np.zeros((16, 3))
    F[2:6, 0] = 100.0   # first cut
    F[12:15, 1] = 50.0  # second cut
    F[11, 0] = 100.0    # a rapid with force is not a cut
    runs = cut_runs(kind, F, np.arange(16))
    assert [list(r) for r in runs] == [[2, 3, 4, 5], [12, 13, 14]]


def test_program_toolpath_and_summary():
    from robomill.apt.reader import read_apt
    from pathlib import Path
    tp = read_apt(Path(__file__).resolve().parent.parent / "samples" / "apt" / "stairway.apt")
    n = 4
    p = np.array([[0, -20, 60], [0, -20, 20], [0, 0, 20], [0, 10, 20.0]])
    prog = program_toolpath(tp, p, np.tile([0, 0, 1.0], (n, 1)),
                            np.array([KIND_RAPID, KIND_RAPID, KIND_FEED, KIND_FEED]),
                            np.array([np.nan, np.nan, 1000.0, 1000.0]), np.full(n, 5000.0),
                            np.array([1, 2, 3, 4]))
    assert prog.kind[0] == KIND_START and np.isnan(prog.feed_mm_min[1])
    assert prog.stock == tp.stock and prog.tools == tp.tools[:1]
    assert np.all(prog.spindle_dir == 1)
    from robomill.simulate.validation import CutError
    ce = lambda m: CutError(1, 1, 10.0, m, m, m, m, m, m)
    s = summarise([Trial(0, (0.9, 1.1), (1.0,) * 6, (ce(0.4),), (ce(0.1),)),
                   Trial(1, (0.8, 1.2), (1.0,) * 6, (ce(0.5),), (ce(0.05),))])
    assert s["trials"] == 2
    assert s["cuts"][0]["gain_percent"]["min"] == pytest.approx(75.0)
    assert s["cuts"][0]["gain_percent"]["max"] == pytest.approx(90.0)


def test_wall_errors_see_a_known_shift_of_the_path():
    """A slot cut 0.5 mm to the left of (and 0.3 mm deeper than) the ideal one: the left
    wall moves out by 0.5, the right one in by 0.5, the floor down by 0.3, read off the
    voxel model within a voxel (0.1 mm)."""
    from pathlib import Path
    from robomill.apt.reader import read_apt
    from robomill.simulate.validation import wall_errors
    tp = read_apt(Path(__file__).resolve().parent.parent / "samples" / "apt" / "stairway.apt")
    y = np.arange(-20.0, 60.0 + 1e-9, 0.3)
    n = len(y) + 1
    ideal = np.column_stack([np.full(n, 30.0), np.r_[-20.0, y], np.r_[40.0, np.full(n - 1, 20.0)]])
    kind = np.r_[KIND_START, np.full(n - 1, KIND_FEED)]
    axis = np.tile([0, 0, 1.0], (n, 1))
    line = np.full(n, 26)
    # feed along +y with the tool along +z: left of the feed is -x
    actual = ideal + [-0.5, 0.0, -0.3]
    runs = [np.arange(2, n)]
    (w,) = wall_errors(tp, ideal, axis, actual, kind, line, runs, voxel_mm=0.1)
    assert w.probes > 50
    assert w.max_left_mm == pytest.approx(0.5, abs=0.1) and w.rms_left_mm == pytest.approx(0.5, abs=0.1)
    assert w.max_right_mm == pytest.approx(0.5, abs=0.1)
    assert w.max_floor_mm == pytest.approx(0.3, abs=0.1)


def test_the_first_pass_stock_is_the_ideal_stock_of_the_wall_errors():
    """nominal_check reuses machine()'s first pass (the program through the ideal points
    simulated in full) as the ideal stock of wall_errors instead of machining it again:
    the same volume steps on the same grid, so the walls are the same numbers."""
    from pathlib import Path
    from robomill.apt.reader import read_apt
    from robomill.simulate.simulation import Placement, SimulationOptions, simulate
    from robomill.simulate.validation import _same_grid, wall_errors
    tp = read_apt(Path(__file__).resolve().parent.parent / "samples" / "apt" / "stairway.apt")
    y = np.arange(-20.0, 40.0 + 1e-9, 0.3)
    n = len(y) + 1
    ideal = np.column_stack([np.full(n, 30.0), np.r_[-20.0, y], np.r_[40.0, np.full(n - 1, 17.0)]])
    kind = np.r_[KIND_START, np.full(n - 1, KIND_FEED)]
    axis = np.tile([0, 0, 1.0], (n, 1))
    line = np.full(n, 26)
    prog = program_toolpath(tp, ideal, axis, kind, np.full(n, 1200.0), np.full(n, 6000.0), line)
    W = np.eye(4)
    W[:3, 3] = [1350.0, -52.5, 500.0]
    res = simulate(prog, Placement(W, 0.0), build_robot(None),
                   options=SimulationOptions(steps_per_rev=36, dynamics=False))
    assert _same_grid(res.grid, tp, 0.1)
    actual = ideal + [-0.3, 0.0, -0.2]
    runs = [np.arange(2, n)]
    fresh = wall_errors(tp, ideal, axis, actual, kind, line, runs, voxel_mm=0.1)
    reused = wall_errors(tp, ideal, axis, actual, kind, line, runs, voxel_mm=0.1,
                         ideal_grid=res.grid)
    assert fresh == reused and fresh[0].probes > 30
    assert fresh[0].max_left_mm == pytest.approx(0.3, abs=0.1)


def test_wall_errors_keep_a_cut_without_a_wall_in_its_place():
    """A cut whose points go along the tool axis (a plunge: no feed across the axis, no
    wall to probe) gets its row with no probes and NaN figures, in the order of the cuts,
    without the 0/0 of a direction across the axis; the cut after it is read as usual."""
    import warnings
    from pathlib import Path
    from robomill.apt.reader import read_apt
    from robomill.simulate.validation import wall_errors
    tp = read_apt(Path(__file__).resolve().parent.parent / "samples" / "apt" / "stairway.apt")
    z = np.arange(40.0, 20.0 - 1e-9, -0.3)
    y = np.arange(-20.0, 40.0 + 1e-9, 0.3)
    plunge = np.column_stack([np.full(len(z), 30.0), np.full(len(z), -20.0), z])
    slot = np.column_stack([np.full(len(y), 30.0), y, np.full(len(y), 20.0)])
    ideal = np.vstack([[[30.0, -20.0, 60.0]], plunge, slot])
    n = len(ideal)
    kind = np.r_[KIND_START, np.full(n - 1, KIND_FEED)]
    axis = np.tile([0, 0, 1.0], (n, 1))
    line = np.r_[np.full(1 + len(z), 25), np.full(len(y), 26)]
    runs = [np.arange(1, 1 + len(z)), np.arange(2 + len(z), n)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b = wall_errors(tp, ideal, axis, ideal + [-0.3, 0.0, 0.0], kind, line, runs,
                           voxel_mm=0.1)
    assert a.first_line == 25 and a.probes == 0 and np.isnan(a.max_left_mm)
    assert b.first_line == 26 and b.probes > 30
    assert b.max_left_mm == pytest.approx(0.3, abs=0.1)
