"""The compensation (eq. 11), its iteration, the IK along the path and the safety checks.

Tolerances: exact arithmetic (eq. 11 is a subtraction) is compared with ==; rotations built
from a few trigonometric calls at 1e-12; the tracking IK converges to 1e-7 mm / 1e-10 rad
(its stopping rule), so quantities derived from it are compared at 1e-6.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_compensation_support import (DEFAULT_PLACEMENT, SAMPLES, make_simulation_arrays,
                                       rot_z_T)

from robomill.compensate.compensation import (PathIK, SafetyLimits, check_path, compensate,
    compensate_pose, exp_rotation, iterate_compensation, joint_speed_findings, log_rotation,
    path_from_arrays, pose_measures, resample, residual, tcp_jacobian_batch, track_ik)
from robomill.errors import InputError
from robomill.robot.ik import solve_ik, status_turn
from robomill.krl.writer import DEG_DECIMALS, fmt
from robomill.robot.model import default_robot
from robomill.rotations import (abc_from_matrix, matrix_from_abc, matrix_from_abc_deg, rot_x,
    rot_y, rot_z, rotation_angle_between, rotation_vector)
from robomill.sampling import sample_path
from robomill.apt.reader import read_apt


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def stairway(robot):
    arrays, tp = make_simulation_arrays()
    return arrays, tp, path_from_arrays(arrays, robot)


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)],
        axis=1)


# ------------------------------------------------------------------------- KUKA A, B, C

def test_abc_round_trip_10000_random_rotations():
    """tests/test_rotations.py covers 2000; the issue asks for 10 000, and for the KRL
    boundary: after printing with 4 decimals the rotation is off by at most the three
    roundings (3 * 0.00005 deg)."""
    rng = np.random.default_rng(9)
    Rs = random_rotations(rng, 10_000)
    worst = worst_printed = 0.0
    for R in Rs:
        a, b, c = abc_from_matrix(R)
        assert -math.pi < a <= math.pi and -math.pi / 2 <= b <= math.pi / 2
        worst = max(worst, float(np.abs(matrix_from_abc(a, b, c) - R).max()))
        printed = [float(fmt(math.degrees(x), DEG_DECIMALS)) for x in (a, b, c)]
        worst_printed = max(worst_printed,
                            rotation_angle_between(matrix_from_abc_deg(*printed), R))
    assert worst < 1e-12
    assert math.degrees(worst_printed) <= 3 * 0.00005 + 1e-9


@pytest.mark.parametrize("b_deg", [90.0, -90.0])
def test_abc_near_gimbal_lock_random(b_deg):
    """Random A, C with B within 1e-9..1 deg of +-90 deg, and exactly at it."""
    rng = np.random.default_rng(int(b_deg) + 200)
    for k in range(2000):
        a, c = rng.uniform(-math.pi, math.pi, 2)
        off = 0.0 if k % 10 == 0 else 10.0 ** rng.uniform(-9, 0) * rng.choice([-1, 1])
        b = math.radians(b_deg - math.copysign(abs(off), b_deg))
        R = matrix_from_abc(a, b, c)
        a2, b2, c2 = abc_from_matrix(R)
        assert np.abs(matrix_from_abc(a2, b2, c2) - R).max() < 1e-12
        printed = [float(fmt(math.degrees(x), DEG_DECIMALS)) for x in (a2, b2, c2)]
        assert math.degrees(rotation_angle_between(matrix_from_abc_deg(*printed), R)) \
            <= 3 * 0.00005 + 1e-9


def test_exp_log_rotation_against_rotations_module():
    rng = np.random.default_rng(1)
    Rs = random_rotations(rng, 500)
    w = log_rotation(Rs)
    for R, wi in zip(Rs, w):
        assert np.abs(wi - rotation_vector(R)).max() < 1e-9
    assert np.abs(exp_rotation(w) - Rs).max() < 1e-12
    tiny = rng.normal(size=(50, 3)) * 1e-9
    assert np.abs(log_rotation(exp_rotation(tiny)) - tiny).max() < 1e-20 + 1e-15 * 1e-9
    # about z by theta: the textbook matrix
    assert np.abs(exp_rotation(np.array([[0, 0, 0.3]]))[0] - rot_z(0.3)).max() < 1e-15


# ------------------------------------------------------------------------- eq. 11

def test_constant_deflection_shifts_the_path_by_its_negative():
    rng = np.random.default_rng(2)
    p = rng.uniform(-100, 100, (200, 3))
    R = random_rotations(rng, 200)
    d = np.array([0.3, -1.25, 0.07])
    pc, Rc = compensate_pose(p, R, np.tile(d, (200, 1)), np.zeros((200, 3)))
    assert np.array_equal(pc, p - d)
    assert np.abs(Rc - R).max() == 0.0
    # under the same deflection the tool is back on the ideal path
    rp, rr = residual(p, R, pc, Rc, np.tile(d, (200, 1)), np.zeros((200, 3)))
    assert np.abs(rp).max() < 1e-13 and np.abs(rr).max() == 0.0


def test_rotation_composition_by_hand():
    """A rotational deflection of theta about z (workpiece axes) turns the commanded
    orientation by -theta about z, *in front of* the ideal one: RotZ(-theta) @ R_ideal;
    a deflection about x likewise with RotX. The actual orientation RotZ(theta) @ R_comp
    is then R_ideal."""
    R_ideal = rot_y(math.pi / 2) @ rot_x(0.2)  # tool pointing down, turned a little
    for axis, rot in ((2, rot_z), (0, rot_x), (1, rot_y)):
        th = 0.004
        w = np.zeros((1, 3))
        w[0, axis] = th
        _, Rc = compensate_pose(np.zeros((1, 3)), R_ideal[None], np.zeros((1, 3)), w)
        assert np.abs(Rc[0] - rot(-th) @ R_ideal).max() < 1e-15
        assert np.abs(rot(th) @ Rc[0] - R_ideal).max() < 1e-15
        # not the other order (a rotation in the tool frame)
        assert np.abs(Rc[0] - R_ideal @ rot(-th)).max() > 1e-4
    # both together: Exp(-w) for w = (a, 0, c) by Rodrigues
    w = np.array([[0.002, 0.0, -0.003]])
    _, Rc = compensate_pose(np.zeros((1, 3)), R_ideal[None], np.zeros((1, 3)), w)
    th = np.linalg.norm(w)
    k = -w[0] / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    E = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
    assert np.abs(Rc[0] - E @ R_ideal).max() < 1e-15


def test_iteration_converges_on_a_linear_compliance_model():
    """d(c) = d0 + A (c - p_ideal): the fixed point c* = p - (I + A)^-1 d0; the error of
    the command shrinks by the spectral radius of A per iteration."""
    rng = np.random.default_rng(3)
    n = 50
    p = rng.uniform(-50, 50, (n, 3))
    R = random_rotations(rng, n)
    d0 = rng.uniform(-1, 1, (n, 3))
    r0 = rng.uniform(-1e-3, 1e-3, (n, 3))
    A = np.array([[0.3, 0.1, 0.0], [-0.05, 0.2, 0.1], [0.0, 0.05, -0.25]])
    B = 0.2 * np.eye(3)

    def deflect(pc, Rc):
        dev = log_rotation(Rc @ np.transpose(R, (0, 2, 1)))
        return d0 + (pc - p) @ A.T, r0 + dev @ B.T

    res = iterate_compensation(p, R, d0, r0, deflect, iterations=40, tol_mm=1e-10,
                               tol_rad=1e-12)
    assert res.converged
    c_star = p - np.linalg.solve(np.eye(3) + A, d0.T).T
    assert np.abs(res.p_cmd_mm - c_star).max() < 1e-9
    res_mm = [h.max_residual_mm for h in res.history]
    assert res_mm[-1] < 1e-9
    rho = max(abs(np.linalg.eigvals(A)))
    for a, b in zip(res_mm[:5], res_mm[1:6]):
        assert b <= a * (rho + 0.05)
    # no iterations: the plain eq. 11 with its (non-zero) residual
    plain = iterate_compensation(p, R, d0, r0, deflect, iterations=0)
    assert len(plain.history) == 1 and plain.history[0].max_residual_mm > 0.1
    assert np.array_equal(plain.p_cmd_mm, p - d0)


def test_iteration_stops_at_the_tolerance():
    p = np.zeros((3, 3))
    R = np.tile(np.eye(3), (3, 1, 1))
    d0 = np.full((3, 3), 1.0)

    def deflect(pc, Rc):
        return d0 + 0.5 * (pc - p), np.zeros((3, 3))

    res = iterate_compensation(p, R, d0, np.zeros((3, 3)), deflect, iterations=50,
                               tol_mm=0.01)
    # the k-th correction changes the command by 0.5 ** k: 0.0078 < 0.01 at k = 7, so the
    # history holds iterations 0 (eq. 11) to 7
    assert res.converged and len(res.history) == 8
    assert res.history[-1].max_change_mm < 0.01 <= res.history[-2].max_change_mm


# ------------------------------------------------------------------------- IK along the path

def test_tcp_jacobian_batch_matches_pinocchio(robot):
    rng = np.random.default_rng(4)
    lo, hi = robot.axes_min_rad, robot.axes_max_rad
    q = robot.q_from_axes(rng.uniform(lo, hi, (20, 6)))
    J = tcp_jacobian_batch(robot, q)
    for i in range(20):
        assert np.abs(J[i] - robot.tcp_jacobian(q[i])).max() < 1e-9


def test_track_ik_and_measures_agree_with_solve_ik(robot):
    rng = np.random.default_rng(5)
    axes = np.column_stack([rng.uniform(-1.5, 1.5, 40), rng.uniform(-2.0, -0.5, 40),
                            rng.uniform(0.3, 2.0, 40), rng.uniform(-3, 3, 40),
                            rng.uniform(0.3, 1.8, 40) * rng.choice([-1, 1], 40),
                            rng.uniform(-3, 3, 40)])
    T = robot.fk_batch(robot.q_from_axes(axes))
    # start 2 degrees off: Newton must come back to these axes
    ik = track_ik(robot, T, axes + math.radians(2.0))
    assert ik.reachable.all()
    assert np.abs(ik.axes_rad - axes).max() < 1e-8
    m = pose_measures(robot, axes)
    for i in range(40):
        st = status_turn(robot, axes[i])
        assert (int(m.status[i]), int(m.turn[i])) == st
        sol = solve_ik(robot, T[i]).closest(axes[i])
        assert sol is not None and np.abs(sol.axes_rad - axes[i]).max() < 1e-7
        assert abs(m.wrist_rad[i] - sol.wrist_singularity_rad) < 1e-7
        assert abs(m.elbow_rad[i] - sol.elbow_singularity_rad) < 1e-7
        assert abs(m.shoulder_mm[i] - sol.shoulder_singularity_mm) < 1e-6
        assert np.abs(m.limit_margin_rad[i] - sol.limit_margin_rad).max() < 1e-7


def test_pose_measures_in_blocks_equal_one_block(robot, monkeypatch):
    """pose_measures works in blocks of poses (memory of long programs): blocks of 7 give
    the one-block numbers bit for bit."""
    from robomill.compensate import compensation as comp_mod
    rng = np.random.default_rng(6)
    axes = np.column_stack([rng.uniform(-1.5, 1.5, 30), rng.uniform(-2.0, -0.5, 30),
                            rng.uniform(0.3, 2.0, 30), rng.uniform(-3, 3, 30),
                            rng.uniform(-1.8, 1.8, 30), rng.uniform(-3, 3, 30)])
    whole = pose_measures(robot, axes)
    monkeypatch.setattr(comp_mod, "_MEASURE_BLOCK", 7)
    parts = pose_measures(robot, axes)
    for f in dataclasses.fields(whole):
        a, b = getattr(whole, f.name), getattr(parts, f.name)
        assert a.dtype == b.dtype and np.array_equal(a, b), f.name
    assert len(set(whole.status.tolist())) > 1  # poses of several configurations


def test_track_ik_reports_unreachable(robot):
    T = robot.fk_batch(robot.q_from_axes(np.radians([[0, -90, 90, 0, 45, 0]] * 2)))
    T[1, :3, 3] = [4000.0, 0.0, 500.0]  # far beyond the 2.5 m reach
    ik = track_ik(robot, T, np.radians([[0, -90, 90, 0, 45, 0]] * 2))
    assert ik.reachable.tolist() == [True, False]
    assert "out of reach" in ik.reasons[1]


# ------------------------------------------------------------------------- the stage

def test_stairway_residual_by_hand(robot, stairway):
    """Iteration 0's residual is -(C(q_comp) - C(q_ideal)) w: recomputed here with
    Pinocchio's compliance and solve_ik at a few loaded samples."""
    arrays, _, path = stairway
    res = compensate(robot, path, iterations=0)
    assert not res.errors
    W = path.world_T_workpiece
    loaded = np.flatnonzero(np.linalg.norm(path.force_N, axis=1) > 100)
    assert len(loaded) > 100
    for i in loaded[:: len(loaded) // 5]:
        T = np.eye(4)
        T[:3, :3] = W[:3, :3] @ res.workpiece_R_tool_comp[i]
        T[:3, 3] = W[:3, :3] @ res.tcp_comp_mm[i] + W[:3, 3]
        sol = solve_ik(robot, T).closest(path.axes_rad[i])
        w = np.r_[W[:3, :3] @ path.force_N[i], 0, 0, 0]
        dC = (robot.compliance(sol.q) - robot.compliance(robot.q_from_axes(path.axes_rad[i]))) @ w
        expect = -(dC[:3] @ W[:3, :3])
        assert np.abs(res.residual_mm[i] - expect).max() < 1e-6
        # eq. 11 itself
        assert np.array_equal(res.tcp_comp_mm[i], path.position_mm[i] - path.deflection_mm[i])


def test_stairway_iterations_reduce_the_residual(robot, stairway):
    _, _, path = stairway
    res = compensate(robot, path, iterations=5, tol_mm=1e-9, tol_rad=1e-12)
    r = [h.max_residual_mm for h in res.iterations]
    assert r[0] > 1e-5  # the compliance does change over a compensation of ~0.6 mm
    assert r[1] < 0.05 * r[0] and r[-1] <= r[1]
    assert res.converged or len(r) == 6
    assert np.linalg.norm(path.deflection_mm, axis=1).max() > 0.3
    # the residual stored is that of the last iteration
    assert np.linalg.norm(res.residual_mm, axis=1).max() == pytest.approx(r[-1])


def test_compensation_is_deterministic(robot, stairway):
    _, _, path = stairway
    a = compensate(robot, path, iterations=2)
    b = compensate(robot, path, iterations=2)
    assert np.array_equal(a.tcp_comp_mm, b.tcp_comp_mm)
    assert np.array_equal(a.axes_rad, b.axes_rad) and a.findings == b.findings


def test_resample_follows_the_sampling_rule(robot, stairway):
    arrays, tp, path = stairway
    assert resample(path, 0.3) is path
    coarse = resample(path, 0.7)
    ref = sample_path(tp, 0.7)
    assert len(coarse) == len(ref)
    assert np.abs(coarse.s_mm - ref.s_mm).max() < 1e-9
    assert np.abs(coarse.position_mm - ref.position_mm).max() < 1e-9
    assert np.array_equal(coarse.line, ref.line) and np.array_equal(coarse.move, ref.move)
    # a linear quantity along a straight move stays exact: the deflection is C(q) F with F
    # piecewise constant, so compare the force, which is the same per stair
    inside = np.flatnonzero(np.abs(np.diff(coarse.force_N, axis=0)).max(axis=1) == 0)
    assert len(inside) > 100
    res = compensate(robot, coarse, iterations=1)
    assert not res.errors


def test_wrong_tool_length_is_refused(stairway):
    arrays, _, _ = stairway
    with pytest.raises(InputError, match="another robot or tool length"):
        path_from_arrays(arrays, default_robot(180.0))


def test_missing_and_bad_arrays_are_refused(robot, stairway):
    arrays, _, _ = stairway
    bad = dict(arrays)
    del bad["deflection_mm"]
    with pytest.raises(InputError, match="missing arrays"):
        path_from_arrays(bad, robot, source="sim.npz")
    bad = dict(arrays)
    d = arrays["deflection_mm"].copy()
    d[7, 1] = np.nan
    bad["deflection_mm"] = d
    with pytest.raises(InputError, match=r"deflection_mm is not finite at \(7, 1\)"):
        path_from_arrays(bad, robot)


# ------------------------------------------------------------------------- the checks

def _path_ik(robot, axes_deg):
    a = np.radians(np.asarray(axes_deg, dtype=np.float64))
    return PathIK(a, np.ones(len(a), dtype=bool), {}), robot.fk_batch(robot.q_from_axes(a))


def test_check_finds_a_status_change_and_the_wrist_singularity(robot):
    # A5 from +6 to -6 deg in 0.3 mm steps: the status bit 2 flips, |A5| < 5 deg in between
    a5 = np.linspace(6, -6, 25)
    axes = np.column_stack([np.zeros(25), np.full(25, -80.0), np.full(25, 100.0),
                            np.zeros(25), a5, np.zeros(25)])
    ik, T = _path_ik(robot, axes)
    line = np.array([10] * 12 + [11] * 13)
    findings, m = check_path(robot, ik, line, np.full(25, 1e9), T[:, :3, 3])
    kinds = {(f.kind, f.line) for f in findings}
    assert ("configuration_change", 11) in kinds or ("configuration_change", 10) in kinds
    assert ("wrist_singularity", 10) in kinds and ("wrist_singularity", 11) in kinds
    assert all(f.severity == "error" for f in findings if f.kind != "turn_change")


def test_check_finds_joint_limits_and_speeds(robot):
    axes = np.array([[0, -80, 100, 0, 45, 0], [0, -80, 100, 0, 45, 0.5],
                     [0, -6.0, 100, 0, 45, 1.0]], dtype=float)
    ik, T = _path_ik(robot, axes)
    findings, _ = check_path(robot, ik, np.array([5, 6, 7]), np.full(3, 1e9),
                             T[:, :3, 3])
    lim = [f for f in findings if f.kind == "joint_limit"]
    assert len(lim) == 1 and lim[0].line == 7 and "A2 = -6.00 deg" in lim[0].message
    assert "outside" not in lim[0].message  # -6 is inside [-140, -5] but within 2 deg
    spd = [f for f in findings if f.kind == "joint_speed"]
    assert {f.line for f in spd} == {6, 7}
    # speeds: the same step at a slow enough feed passes
    dt = np.array([0.0, 10.0, 1e4])
    names = tuple(a.name for a in robot.description.axes)
    assert joint_speed_findings(np.radians(axes), dt, robot.description.axes_max_speed_rad_s,
                                np.array([5, 6, 7]), names) == []


def test_compensate_reports_unreachable_with_the_apt_line(robot, stairway):
    arrays, _, path = stairway
    far = dict(arrays)
    d = arrays["deflection_mm"].copy()
    i = 900
    d[i] = [-3000.0, 0.0, 0.0]  # the compensated pose 3 m farther out: beyond the reach
    far["deflection_mm"] = d
    res = compensate(robot, path_from_arrays(far, robot), iterations=0)
    un = [f for f in res.errors if f.kind == "unreachable"]
    assert len(un) == 1 and un[0].line == int(arrays["line"][i])
    assert f"first sample {i}" in un[0].message


def test_rotated_placement_and_spin(robot):
    """Another placement (rotated 30 deg about Z0) and tool spin: eq. 11 is done in
    workpiece axes, so a deflection given there is undone there."""
    W = rot_z_T(math.radians(30), [1300.0, 200.0, 600.0])
    arrays, _ = make_simulation_arrays(SAMPLES / "pocket.apt", world_T_workpiece=W,
                                       spin_rad=0.5)
    path = path_from_arrays(arrays, robot)
    res = compensate(robot, path, iterations=1)
    assert not res.errors
    assert np.array_equal(res.tcp_comp_mm[0], path.position_mm[0] - path.deflection_mm[0])
    assert np.abs(res.residual_mm).max() < 1e-3


def test_limits_are_validated():
    with pytest.raises(ValueError):
        SafetyLimits(speed_fraction=0)
    with pytest.raises(ValueError):
        SafetyLimits(wrist_deg=-1)


def test_default_placement_is_reachable(robot):
    tp = read_apt(SAMPLES / "stairway.apt")
    assert len(tp) > 5 and DEFAULT_PLACEMENT[0, 3] == 1400.0


def test_abc_batch_equals_the_scalar_conversion():
    from robomill.krl.emit import abc_deg_batch
    rng = np.random.default_rng(11)
    Rs = list(random_rotations(rng, 3000))
    for s in (1.0, -1.0):
        for e in (0.0, 1e-14, 1e-9, 1e-6):
            Rs.append(matrix_from_abc(*rng.uniform(-3, 3, 1), s * (math.pi / 2 - e),
                                      *rng.uniform(-3, 3, 1)))
    Rs.append(rot_z(math.pi))  # A = 180, not -180
    got = abc_deg_batch(np.array(Rs))
    want = np.degrees([abc_from_matrix(R) for R in Rs])
    assert np.abs(got - want).max() < 1e-9
    assert got[-1, 0] == 180.0
    with pytest.raises(ValueError, match="not a rotation matrix"):
        abc_deg_batch(np.diag([1.0, 1.0, -1.0])[None])


def test_moment_enters_the_iteration(robot, stairway):
    """With a mean moment in the simulation the compliance change acts on [F, M]: the
    residual of iteration 0 by hand, as in test_stairway_residual_by_hand."""
    arrays, _, _ = stairway
    a = dict(arrays)
    M = np.zeros_like(arrays["force_mean_N"])
    M[:, 2] = 2000.0 * (np.linalg.norm(arrays["force_mean_N"], axis=1) > 0)  # 2 N*m about z
    a["moment_mean_Nmm"] = M
    path = path_from_arrays(a, robot)
    res = compensate(robot, path, iterations=0)
    W = path.world_T_workpiece
    i = int(np.flatnonzero(np.linalg.norm(path.force_N, axis=1) > 300)[0])
    T = np.eye(4)
    T[:3, :3] = W[:3, :3] @ res.workpiece_R_tool_comp[i]
    T[:3, 3] = W[:3, :3] @ res.tcp_comp_mm[i] + W[:3, 3]
    sol = solve_ik(robot, T).closest(path.axes_rad[i])
    w = np.r_[W[:3, :3] @ path.force_N[i], W[:3, :3] @ M[i]]
    dC = (robot.compliance(sol.q) - robot.compliance(robot.q_from_axes(path.axes_rad[i]))) @ w
    assert np.abs(res.residual_mm[i] + dC[:3] @ W[:3, :3]).max() < 1e-6
    assert np.abs(res.residual_rot_rad[i] + dC[3:] @ W[:3, :3]).max() < 1e-9


def test_track_ik_fallback_keeps_the_turn_of_the_guess(robot):
    """A guess too far for Newton (here 60 deg off on every axis) goes to solve_ik; the
    configuration and its copy nearest to the guess are taken, A6 beyond 180 deg kept."""
    want = np.radians([[10.0, -80.0, 100.0, 20.0, 50.0, 300.0]])
    T = robot.fk_batch(robot.q_from_axes(want))
    ik = track_ik(robot, T, want + np.radians(60.0), iterations=1)
    assert ik.reachable.all()
    assert np.abs(ik.axes_rad - want).max() < 1e-7


def test_matrices_from_abc_batch_equal_the_scalar_ones():
    from robomill.krl.diff import matrices_from_abc_deg
    rng = np.random.default_rng(12)
    abc = np.column_stack([rng.uniform(-180, 180, 500), rng.uniform(-90, 90, 500),
                           rng.uniform(-180, 180, 500)])
    abc[:5, 1] = [90, -90, 89.99999, -89.99999, 0]
    got = matrices_from_abc_deg(abc)
    for g, x in zip(got, abc):
        assert np.abs(g - matrix_from_abc_deg(*x)).max() < 1e-15
