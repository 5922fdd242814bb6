"""Offline compensation of the simulated deflection (the paper's section 8, eq. 11) and the
safety check of the compensated poses.

The simulation predicts, at every path sample ``s``, the TCP deflection under the process
load: a translation ``dp(s)`` and a rotation vector ``dtheta(s)`` (workpiece axes). The
robot is then commanded to the mirrored pose, eq. 11:

    p_comp(s) = p_ideal(s) - dp(s)
    R_comp(s) = Exp(-dtheta(s)) @ R_ideal(s)

(``R`` = ``workpiece_R_tool``; ``Exp`` the rotation of a rotation vector). Under the same
load the deflected tool then sits at ``p_comp + dp`` with ``Exp(dtheta) @ R_comp``: back on
the ideal path.

Iteration (beyond the paper). The deflection at the compensated pose is not exactly the
one at the ideal pose: the compliance ``C(q)`` of the robot changes with the axis angles.
Iteration ``k`` predicts the deflection at the commanded pose ``c_k`` as

    d(c_k) = d_sim + [C(q(c_k)) - C(q_ideal)] @ w

with ``d_sim`` the simulated deflection (static plus dynamic mean, as the simulation
computed it), ``w = [F_mean, M_mean]`` the simulated mean force and moment about the TCP
(world axes; the moment is 0 when the simulation gives none) and ``q(c)`` the inverse
kinematics of the commanded pose (tracked from the ideal axis angles). So only the change
of the static compliance between the ideal and the commanded pose is re-computed; the
simulated forces are kept. That is deliberate: the compensated tool cuts, by
construction, along the ideal path (up to the residual), which is the geometry the
simulation computed the engagement and forces for. Re-running ``robomill.simulate`` on the
compensated path would be wrong, not better: it removes material at the commanded path
(its engagement does not include the static deflection), so it would compute the forces of
a tool at ``p_comp`` rather than where the compensated tool actually is. (A force re-run at
the predicted actual path would go into ``robot_deflection_model``'s ``deflect``.)
The next command is ``c_{k+1} = ideal - d(c_k)``
(translation and rotation alike); the iteration stops after ``iterations`` corrections or
when the largest change of the command falls below ``tol_mm`` (and ``tol_rad``).

The predicted residual of an iteration is the ideal path minus the predicted actual TCP
path, ``p_ideal - (c_k + d(c_k))`` (and the rotation vector of
``R_ideal @ R_actual^T``), reported for ``k = 0`` (plain eq. 11) and each further
iteration.

Checks (every compensated pose): reachable (inverse kinematics), inside the joint limits
with a margin, away from the wrist, elbow and shoulder singularities, no change of the
KUKA status along the path (LIN motions keep the status of their start: a change means a
singularity is crossed; a change of a turn bit is an axis crossing 0 deg, which a LIN
motion does by itself, and is listed as a warning), and joint speeds within the robot's at
the programmed feed (finite differences of the axis angles between samples divided by the
time the TCP takes for the commanded step at the path speed). Findings name the move's APT
line.

Pure library: no printing; units mm, rad, s, N inside.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from robomill.errors import Finding
from robomill.robot import RobotModel, elbow_phi_rad, solve_ik
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START

DEFAULT_STEP_MM = 0.3
TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------------------
# rotation helpers (batched)
# ----------------------------------------------------------------------------------------

def _hat(w: np.ndarray) -> np.ndarray:
    n = w.shape[0]
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -w[:, 2], w[:, 1]
    K[:, 1, 0], K[:, 1, 2] = w[:, 2], -w[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -w[:, 1], w[:, 0]
    return K


def exp_rotation(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of rotation vectors w (n, 3) (Rodrigues, exact, accurate
    for tiny angles)."""
    w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th * th / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th * th / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    K = _hat(w)
    return np.eye(3)[None] + a[:, None, None] * K + b[:, None, None] * (K @ K)


def log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of rotation matrices (n, 3, 3), angles in [0, pi)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                        R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(w, axis=1)
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    th = np.arctan2(s, c)
    small = s < 1e-12
    f = np.where(small, 1.0, th / np.where(small, 1.0, s))
    out = w * f[:, None]
    near_pi = small & (c < 0)
    if np.any(near_pi):
        from robomill.rotations import rotation_vector
        for i in np.flatnonzero(near_pi):
            out[i] = rotation_vector(R[i])
    return out


def compensate_pose(p_ideal_mm: np.ndarray, R_ideal: np.ndarray, dp_mm: np.ndarray,
                    drot_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 11 for many poses: ``p_ideal - dp`` and ``Exp(-drot) @ R_ideal`` (all arrays in
    the same frame; p (n, 3), R (n, 3, 3), dp (n, 3) mm, drot (n, 3) rad)."""
    p = np.asarray(p_ideal_mm, dtype=np.float64) - np.asarray(dp_mm, dtype=np.float64)
    R = exp_rotation(-np.asarray(drot_rad, dtype=np.float64)) @ np.asarray(R_ideal)
    return p, R


def residual(p_ideal_mm: np.ndarray, R_ideal: np.ndarray, p_cmd_mm: np.ndarray,
             R_cmd: np.ndarray, dp_mm: np.ndarray,
             drot_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal minus predicted actual pose when ``(p_cmd, R_cmd)`` is commanded and deflects
    by ``(dp, drot)``: translation (n, 3) mm and rotation vector of
    ``R_ideal @ R_actual^T`` (n, 3) rad."""
    p_act = p_cmd_mm + dp_mm
    R_act = exp_rotation(drot_rad) @ R_cmd
    return p_ideal_mm - p_act, log_rotation(R_ideal @ np.transpose(R_act, (0, 2, 1)))


# A deflection model: commanded poses (p (n, 3), R (n, 3, 3)) -> (dp (n, 3), drot (n, 3)),
# all in the same frame.
DeflectionModel = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class IterationRecord:
    iteration: int
    max_residual_mm: float
    rms_residual_mm: float
    max_residual_rot_rad: float
    max_change_mm: float  # largest change of the command from the previous iteration
    max_change_rad: float

    def to_dict(self) -> dict:
        return {"iteration": self.iteration, "max_residual_mm": self.max_residual_mm,
                "rms_residual_mm": self.rms_residual_mm,
                "max_residual_rot_rad": self.max_residual_rot_rad,
                "max_change_mm": self.max_change_mm, "max_change_rad": self.max_change_rad}


@dataclass(frozen=True)
class IterationResult:
    p_cmd_mm: np.ndarray
    R_cmd: np.ndarray
    residual_mm: np.ndarray
    residual_rot_rad: np.ndarray
    history: tuple[IterationRecord, ...]
    converged: bool


def iterate_compensation(p_ideal_mm: np.ndarray, R_ideal: np.ndarray,
                         dp0_mm: np.ndarray, drot0_rad: np.ndarray,
                         deflect: DeflectionModel, *, iterations: int = 0,
                         tol_mm: float = 1e-3, tol_rad: float = 1e-6) -> IterationResult:
    """Eq. 11 with the deflection ``(dp0, drot0)`` predicted at the ideal pose, then up to
    ``iterations`` fixed-point corrections ``c_{k+1} = ideal - deflect(c_k)``, stopping when
    the command changes by less than ``tol_mm`` and ``tol_rad``. The residual of every
    iteration is predicted with ``deflect`` at its command."""
    if iterations < 0:
        raise ValueError(f"iterations {iterations} must be >= 0")
    p_ideal = np.asarray(p_ideal_mm, dtype=np.float64)
    R_ideal = np.asarray(R_ideal, dtype=np.float64)
    p, R = compensate_pose(p_ideal, R_ideal, dp0_mm, drot0_rad)
    history: list[IterationRecord] = []
    change_mm = float(np.abs(np.asarray(dp0_mm)).max(initial=0.0))
    change_rad = float(np.abs(np.asarray(drot0_rad)).max(initial=0.0))
    converged = False
    k = 0
    while True:
        dp, drot = deflect(p, R)
        res_p, res_r = residual(p_ideal, R_ideal, p, R, dp, drot)
        history.append(_record(k, res_p, res_r, change_mm, change_rad))
        if k > 0 and change_mm < tol_mm and change_rad < tol_rad:
            converged = True
            break
        if k >= iterations:
            break
        p_new, R_new = compensate_pose(p_ideal, R_ideal, dp, drot)
        change_mm = float(np.abs(p_new - p).max(initial=0.0))
        change_rad = float(np.abs(log_rotation(
            R_new @ np.transpose(R, (0, 2, 1)))).max(initial=0.0)) if len(R) else 0.0
        p, R = p_new, R_new
        k += 1
    return IterationResult(p, R, res_p, res_r, tuple(history), converged)


def _record(k: int, res_p: np.ndarray, res_r: np.ndarray, ch_mm: float,
            ch_rad: float) -> IterationRecord:
    n = np.linalg.norm(res_p, axis=1) if len(res_p) else np.zeros(1)
    nr = np.linalg.norm(res_r, axis=1) if len(res_r) else np.zeros(1)
    return IterationRecord(k, float(n.max()), float(math.sqrt(float(np.mean(n * n)))),
                           float(nr.max()), ch_mm, ch_rad)


# ----------------------------------------------------------------------------------------
# the path from the simulation
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SimulatedPath:
    """The simulated samples the compensation works on (workpiece frame and axes).

    ``workpiece_R_tool`` (P, 3, 3) is the ideal TCP orientation (the robot model's tool
    frame: x the working direction, -tool_axis), from the forward kinematics of the
    simulation's ideal axis angles; ``axes_rad`` those angles (the starting guesses of the
    inverse kinematics); ``force_N`` the mean force on the tool per sample."""

    s_mm: np.ndarray
    position_mm: np.ndarray
    tool_axis: np.ndarray
    workpiece_R_tool: np.ndarray
    deflection_mm: np.ndarray
    deflection_rot_rad: np.ndarray
    force_N: np.ndarray
    axes_rad: np.ndarray
    move: np.ndarray
    line: np.ndarray
    kind: np.ndarray
    feed_mm_min: np.ndarray
    spindle_rpm: np.ndarray
    world_T_workpiece: np.ndarray
    moment_Nmm: np.ndarray | None = None  # mean moment about the TCP, workpiece axes

    def __len__(self) -> int:
        return len(self.s_mm)

    @property
    def moment(self) -> np.ndarray:
        return np.zeros_like(self.force_N) if self.moment_Nmm is None else self.moment_Nmm


def _runs(move: np.ndarray) -> list[tuple[int, int]]:
    """[lo, hi) index ranges of consecutive samples with the same move index."""
    if len(move) == 0:
        return []
    cut = np.flatnonzero(np.diff(move) != 0) + 1
    starts = np.r_[0, cut]
    ends = np.r_[cut, len(move)]
    return list(zip(starts.tolist(), ends.tolist()))


def resample(path: SimulatedPath, step_mm: float) -> SimulatedPath:
    """The same path sampled every ``step_mm`` with robomill's sampling rule (each move in
    ``ceil(length / step)`` equal pieces, its end a sample; robomill/sampling.py). Returns
    ``path`` itself when its samples already follow that rule. Positions, deflections,
    forces and axis angles are interpolated linearly in s between the simulation's samples,
    tool axes likewise and normalised, orientations by the rotation vector relative to the
    earlier sample; line, kind, feed and speed are those of the move."""
    if not (step_mm > 0 and math.isfinite(step_mm)):
        raise ValueError(f"sampling step {step_mm} mm must be > 0")
    runs = _runs(path.move)
    plan: list[tuple[int, int, int]] = []  # (lo, hi, pieces)
    same = True
    for j, (lo, hi) in enumerate(runs):
        if j == 0 and path.kind[lo] == KIND_START:
            plan.append((lo, hi, hi - lo))
            same &= hi - lo == 1
            continue
        s0 = path.s_mm[lo - 1] if lo > 0 else path.s_mm[lo]
        length = float(path.s_mm[hi - 1] - s0)
        pieces = max(1, int(math.ceil(length / step_mm - 1e-9)))
        plan.append((lo, hi, pieces))
        same &= pieces == hi - lo
    if same:
        return path
    idx_lo: list[np.ndarray] = []
    frac: list[np.ndarray] = []
    s_new: list[np.ndarray] = []
    src: list[np.ndarray] = []
    for j, (lo, hi, pieces) in enumerate(plan):
        if j == 0 and path.kind[lo] == KIND_START:
            s_new.append(path.s_mm[lo:lo + 1])
            idx_lo.append(np.array([lo]))
            frac.append(np.array([0.0]))
            src.append(np.array([lo]))
            continue
        # the move's samples, with the previous move's end as its start
        a = lo - 1 if lo > 0 else lo
        s_nodes = path.s_mm[a:hi]
        s0, s1 = float(s_nodes[0]), float(s_nodes[-1])
        t = np.arange(1, pieces + 1) / pieces
        s = s0 + t * (s1 - s0)
        s[-1] = s1
        k = np.clip(np.searchsorted(s_nodes, s, side="left") - 1, 0, len(s_nodes) - 2) \
            if len(s_nodes) > 1 else np.zeros(len(s), dtype=np.int64)
        ds = s_nodes[k + 1] - s_nodes[k] if len(s_nodes) > 1 else np.ones(len(s))
        f = np.where(ds > 0, (s - s_nodes[k]) / np.where(ds > 0, ds, 1.0), 1.0)
        s_new.append(s)
        idx_lo.append(a + k)
        frac.append(np.clip(f, 0.0, 1.0))
        src.append(np.full(len(s), hi - 1))
    i0 = np.concatenate(idx_lo)
    fr = np.concatenate(frac)
    i1 = np.minimum(i0 + 1, len(path) - 1)
    i1 = np.where(fr == 0.0, i0, i1)
    which = np.concatenate(src)

    def lerp(a: np.ndarray) -> np.ndarray:
        f = fr.reshape((-1,) + (1,) * (a.ndim - 1))
        return a[i0] + f * (a[i1] - a[i0])

    ax = lerp(path.tool_axis)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    R0, R1 = path.workpiece_R_tool[i0], path.workpiece_R_tool[i1]
    w = log_rotation(R1 @ np.transpose(R0, (0, 2, 1)))
    R = exp_rotation(w * fr[:, None]) @ R0
    return SimulatedPath(
        s_mm=np.concatenate(s_new), position_mm=lerp(path.position_mm), tool_axis=ax,
        workpiece_R_tool=R, deflection_mm=lerp(path.deflection_mm),
        deflection_rot_rad=lerp(path.deflection_rot_rad), force_N=lerp(path.force_N),
        axes_rad=lerp(path.axes_rad), move=path.move[which], line=path.line[which],
        kind=path.kind[which], feed_mm_min=path.feed_mm_min[which],
        spindle_rpm=path.spindle_rpm[which], world_T_workpiece=path.world_T_workpiece,
        moment_Nmm=None if path.moment_Nmm is None else lerp(path.moment_Nmm))


# ----------------------------------------------------------------------------------------
# inverse kinematics along the path
# ----------------------------------------------------------------------------------------

def tcp_jacobian_batch(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """6x6 TCP Jacobians (world axes at the TCP) for many poses (n, 6) -> (n, 6, 6).

    Each actuated axis turns about the z axis of its frame, where that frame's elastic z
    rotation turns too (robot.py: the bushing follows ``RotZ(theta_i)``), so its column
    is ``theta_sign`` times that elastic column of the batch kernel."""
    Je = robot.elastic_jacobian_batch(q)
    J = np.empty((Je.shape[0], 6, 6))
    for i, f in enumerate(robot.description.frames):
        if f.axis:
            J[:, :, f.axis - 1] = f.theta_sign * Je[:, :, 3 * i + 2]
    return J


@dataclass(frozen=True)
class PathIK:
    """Axis angles (rad) along a path, tracked continuously from starting guesses;
    ``reachable`` per pose and, where not, ``reason``."""

    axes_rad: np.ndarray
    reachable: np.ndarray
    reasons: dict = field(default_factory=dict)


_IK_BLOCK = 8192  # poses per block of track_ik's Newton steps


def _newton_block(robot: RobotModel, T: np.ndarray, q: np.ndarray, iterations: int,
                  tol_mm: float, tol_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """track_ik's Newton steps on the poses T (n, 4, 4) from the model angles q (n, 6):
    (q, converged)."""
    q = q.copy()
    ok = np.zeros(len(T), dtype=bool)
    if len(T):
        for _ in range(iterations):
            F = robot.fk_batch(q)
            dp = T[:, :3, 3] - F[:, :3, 3]
            dr = log_rotation(T[:, :3, :3] @ np.transpose(F[:, :3, :3], (0, 2, 1)))
            ok = (np.abs(dp).max(axis=1) < tol_mm) & (np.abs(dr).max(axis=1) < tol_rad)
            if ok.all():
                break
            todo = np.flatnonzero(~ok)
            J = tcp_jacobian_batch(robot, q[todo])
            rhs = np.concatenate([dp[todo], dr[todo]], axis=1)
            # near-singular Jacobians (Hadamard ratio |det J| / prod |columns| ~ 0) are
            # left to the fallback below; the ratio is a cheap stand-in for the condition
            hadamard = np.abs(np.linalg.det(J)) / np.prod(np.linalg.norm(J, axis=1), axis=1)
            good = np.isfinite(hadamard) & (hadamard > 1e-12)
            step = np.zeros((len(todo), 6))
            if good.any():
                step[good] = np.linalg.solve(J[good], rhs[good][:, :, None])[:, :, 0]
            # limit the step: Newton far from the solution must not jump configurations
            big = np.abs(step).max(axis=1)
            scale = np.where(big > 0.2, 0.2 / np.where(big > 0, big, 1.0), 1.0)
            q[todo] += step * scale[:, None]
        else:
            F = robot.fk_batch(q)
            dp = T[:, :3, 3] - F[:, :3, 3]
            dr = log_rotation(T[:, :3, :3] @ np.transpose(F[:, :3, :3], (0, 2, 1)))
            ok = (np.abs(dp).max(axis=1) < tol_mm) & (np.abs(dr).max(axis=1) < tol_rad)
    return q, ok


def track_ik(robot: RobotModel, world_T_tool: np.ndarray, axes_guess_rad: np.ndarray, *,
             iterations: int = 12, tol_mm: float = 1e-7, tol_rad: float = 1e-10) -> PathIK:
    """Axis angles of many TCP poses (n, 4, 4), each found by Newton steps on the forward
    kinematics from its guess (n, 6): the solution the robot reaches continuously from the
    guess (no wrapping, no change of configuration). A pose where Newton does not converge
    is solved by :func:`robomill.robot.ik.solve_ik` (every solution) and the one nearest to its
    guess is taken; if there is none, it is unreachable."""
    T = np.asarray(world_T_tool, dtype=np.float64)
    n = T.shape[0]
    q = robot.q_from_axes(np.asarray(axes_guess_rad, dtype=np.float64)).copy()
    ok = np.zeros(n, dtype=bool)
    # Newton in blocks of poses: the Jacobians (1.2 kB a pose) of a long path are never
    # held at once; each pose's steps depend on it alone, so the numbers are the same
    for b0 in range(0, n, _IK_BLOCK):
        b1 = min(b0 + _IK_BLOCK, n)
        q[b0:b1], ok[b0:b1] = _newton_block(robot, T[b0:b1], q[b0:b1], iterations,
                                            tol_mm, tol_rad)
    axes = robot.axes_from_q(q)
    reasons: dict[int, str] = {}
    for i in np.flatnonzero(~ok):
        res = solve_ik(robot, T[i], within_limits=False)
        if not res.solutions:
            reasons[int(i)] = res.reason or "no inverse kinematics solution"
            continue
        g = np.asarray(axes_guess_rad)[i]
        # each configuration's copy (axes +- 360 deg) nearest to the guess, then the nearest
        copies = [s.axes_rad + TWO_PI * np.round((g - s.axes_rad) / TWO_PI)
                  for s in res.solutions]
        axes[i] = min(copies, key=lambda a: float(np.abs(a - g).max()))
        ok[i] = True
    return PathIK(axes, ok, reasons)


@dataclass(frozen=True)
class PoseMeasures:
    """Per pose: KUKA status and turn, the smallest joint-limit margin (rad, negative
    outside) and its axis, the distances to the wrist (rad), elbow (rad) and shoulder (mm)
    singularities, as robomill.robot.ik measures them."""

    status: np.ndarray
    turn: np.ndarray
    limit_margin_rad: np.ndarray  # (n, 6)
    wrist_rad: np.ndarray
    elbow_rad: np.ndarray
    shoulder_mm: np.ndarray


_MEASURE_BLOCK = 16384  # poses per block of pose_measures' forward kinematics


def pose_measures(robot: RobotModel, axes_rad: np.ndarray) -> PoseMeasures:
    """Vectorised status, turn, margins and singularity distances (robomill.ik's
    definitions; tests/test_compensation.py checks them against ``solve_ik``), in blocks
    of poses (each pose computed alone: the blocks give the whole array's numbers)."""
    a = np.asarray(axes_rad, dtype=np.float64).reshape(-1, 6)
    if len(a) <= _MEASURE_BLOCK:
        return _pose_measures(robot, a)
    parts = [_pose_measures(robot, a[b0:b0 + _MEASURE_BLOCK])
             for b0 in range(0, len(a), _MEASURE_BLOCK)]
    return PoseMeasures(*(np.concatenate([getattr(p, f.name) for p in parts])
                          for f in fields(PoseMeasures)))


def _pose_measures(robot: RobotModel, a: np.ndarray) -> PoseMeasures:
    q = robot.q_from_axes(a)
    fr = robot.description.frames
    T = robot.fk_batch(q) if len(a) else np.zeros((0, 4, 4))
    R = T[:, :3, :3]
    d8 = fr[7].xyz_mm[2]
    wc = T[:, :3, 3] - R @ robot.tcp_offset_mm - d8 * R[:, :, 2]
    s = {f.axis: f.theta_sign for f in fr if f.axis}
    th1 = s[1] * q[:, 0]
    x_a1 = np.cos(th1) * wc[:, 0] + np.sin(th1) * wc[:, 1]
    phi = elbow_phi_rad(robot)
    a5 = a[:, 4]
    status = ((x_a1 < 0).astype(np.int64) | ((a[:, 2] >= phi).astype(np.int64) << 1)
              | ((~(((0 <= a5) & (a5 < math.pi)) | (a5 < -math.pi))).astype(np.int64) << 2))
    turn = ((a < 0).astype(np.int64) << np.arange(6)).sum(axis=1)
    margin = np.minimum(a - robot.axes_min_rad, robot.axes_max_rad - a)
    wrist = np.abs(np.remainder(s[5] * q[:, 4] + math.pi / 2, math.pi) - math.pi / 2)
    th3 = s[3] * q[:, 2]
    th3_str = s[3] * robot.q_from_axes(np.r_[0, 0, phi, 0, 0, 0])[2]
    elbow = np.abs(np.remainder(th3 - th3_str + math.pi / 2, math.pi) - math.pi / 2)
    shoulder = np.hypot(wc[:, 0], wc[:, 1])
    return PoseMeasures(status, turn, margin, wrist, elbow, shoulder)


# ----------------------------------------------------------------------------------------
# checks
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SafetyLimits:
    """What a compensated pose must keep (defaults: a conservative milling cell).

    ``joint_margin_deg``: distance of every axis from its limits; ``wrist_deg``: |A5| from
    the A4/A6 alignment; ``elbow_deg``: A3 from the stretched arm; ``shoulder_mm``: the
    wrist centre's distance from the A1 axis; ``speed_fraction``: share of each axis's
    maximum speed that the path may use."""

    joint_margin_deg: float = 2.0
    wrist_deg: float = 5.0
    elbow_deg: float = 5.0
    shoulder_mm: float = 100.0
    speed_fraction: float = 1.0

    def __post_init__(self) -> None:
        for k in ("joint_margin_deg", "wrist_deg", "elbow_deg", "shoulder_mm"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} {v} must be >= 0")
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"speed_fraction {self.speed_fraction} must be in (0, 1]")

    def to_dict(self) -> dict:
        return {"joint_margin_deg": self.joint_margin_deg, "wrist_deg": self.wrist_deg,
                "elbow_deg": self.elbow_deg, "shoulder_mm": self.shoulder_mm,
                "speed_fraction": self.speed_fraction}


def _grouped(mask: np.ndarray, line: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(APT line, indices) of the samples flagged in ``mask``, one entry per run of flagged
    samples of the same line, in path order."""
    out: list[tuple[int, list[int]]] = []
    for i in np.flatnonzero(mask):
        ln = int(line[i])
        if out and out[-1][0] == ln:
            out[-1][1].append(int(i))
        else:
            out.append((ln, [int(i)]))
    return [(ln, np.array(ix, dtype=np.int64)) for ln, ix in out]


def sample_times_s(p_cmd_mm: np.ndarray, vel_mm_s: np.ndarray) -> np.ndarray:
    """Time (s) from sample i-1 to i (0 for the first): the commanded TCP step at the path
    speed of sample i's move."""
    dt = np.zeros(len(p_cmd_mm))
    if len(p_cmd_mm) > 1:
        dt[1:] = np.linalg.norm(np.diff(p_cmd_mm, axis=0), axis=1) / vel_mm_s[1:]
    return dt


def joint_speed_findings(axes_rad: np.ndarray, dt_s: np.ndarray, max_speed_rad_s: np.ndarray,
                         line: np.ndarray, names: tuple[str, ...],
                         speed_fraction: float = 1.0,
                         sample_index: np.ndarray | None = None) -> list[Finding]:
    """Axis speeds by finite differences (|A_i - A_{i-1}| / dt_i) against the maximum
    speeds times ``speed_fraction``; one error per APT line, naming the worst axis. Steps
    without a TCP translation (dt = 0) are pure reorientations, which the controller times
    by its orientation speed, and are not checked."""
    if len(axes_rad) < 2:
        return []
    sid = np.arange(len(axes_rad)) if sample_index is None else np.asarray(sample_index)
    da = np.abs(np.diff(axes_rad, axis=0))
    dt = dt_s[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(dt[:, None] > 0, da / np.where(dt > 0, dt, 1.0)[:, None], 0.0)
    ratio = speed / (max_speed_rad_s * speed_fraction)
    worst = ratio.max(axis=1)
    bad = np.r_[False, worst > 1.0]
    out = []
    ratio_full = np.vstack([np.zeros((1, 6)), ratio])
    speed_full = np.vstack([np.zeros((1, 6)), speed])
    for ln, ix in _grouped(bad, line):
        cnt = len(ix)
        j = int(ix[np.argmax(ratio_full[ix].max(axis=1))])
        k = int(np.argmax(ratio_full[j]))
        out.append(Finding("joint_speed", (
            f"{names[k]} needs {math.degrees(speed_full[j, k]):.1f} deg/s at sample {sid[j]} "
            f"(limit {math.degrees(max_speed_rad_s[k] * speed_fraction):.1f} deg/s; "
            f"{cnt} samples of this move too fast): lower the feed"), ln))
    return out


def check_path(robot: RobotModel, ik: PathIK, line: np.ndarray, vel_mm_s: np.ndarray,
               p_cmd_mm: np.ndarray, limits: SafetyLimits = SafetyLimits(),
               sample_index: np.ndarray | None = None
               ) -> tuple[list[Finding], PoseMeasures]:
    """Every check of the module doc on the tracked axis angles of a commanded path
    (``vel_mm_s``: path speed of the move ending at each pose; ``sample_index``: the
    numbers by which messages name the poses, default 0, 1, ...)."""
    findings: list[Finding] = []
    sid = np.arange(len(line)) if sample_index is None else np.asarray(sample_index)
    names = tuple(a.name for a in robot.description.axes)
    unreach = ~ik.reachable
    for ln, ix in _grouped(unreach, line):
        i, cnt = int(ix[0]), len(ix)
        why = ik.reasons.get(i, "no IK solution")
        findings.append(Finding("unreachable", f"{cnt} compensated poses cannot be reached, "
                                f"first sample {sid[i]}: {why}", ln))
    m = pose_measures(robot, np.where(ik.reachable[:, None], ik.axes_rad, 0.0))
    ok = ik.reachable
    lim_deg = np.degrees(robot.axes_min_rad), np.degrees(robot.axes_max_rad)
    margin = m.limit_margin_rad
    need = math.radians(limits.joint_margin_deg)
    bad = ok & (margin.min(axis=1) < need)
    for ln, ix in _grouped(bad, line):
        cnt = len(ix)
        j = int(ix[np.argmin(margin[ix].min(axis=1))])
        k = int(np.argmin(margin[j]))
        a = math.degrees(ik.axes_rad[j, k])
        where = "outside" if margin[j, k] < 0 else "within"
        findings.append(Finding("joint_limit", (
            f"{names[k]} = {a:.2f} deg at sample {sid[j]} is {where} {limits.joint_margin_deg:g} "
            f"deg of its limits [{lim_deg[0][k]:.0f}, {lim_deg[1][k]:.0f}] "
            f"({cnt} samples of this move)"), ln))
    for kind, arr, need_v, unit, what in (
            ("wrist_singularity", m.wrist_rad, math.radians(limits.wrist_deg), "deg",
             "A5 from the A4/A6 alignment"),
            ("elbow_singularity", m.elbow_rad, math.radians(limits.elbow_deg), "deg",
             "A3 from the stretched arm"),
            ("shoulder_singularity", m.shoulder_mm, limits.shoulder_mm, "mm",
             "the wrist centre from the A1 axis")):
        bad = ok & (arr < need_v)
        for ln, ix in _grouped(bad, line):
            cnt = len(ix)
            j = int(ix[np.argmin(arr[ix])])
            v = math.degrees(arr[j]) if unit == "deg" else arr[j]
            lim = math.degrees(need_v) if unit == "deg" else need_v
            findings.append(Finding(kind, f"{what} is {v:.2f} {unit} at sample {sid[j]} "
                                    f"(at least {lim:g} {unit}; {cnt} samples)", ln))
    # configuration changes between consecutive reachable samples
    both = ok[1:] & ok[:-1]
    st = np.r_[False, both & (m.status[1:] != m.status[:-1])]
    for ln, ix in _grouped(st, line):
        i = int(ix[0])
        findings.append(Finding("configuration_change", (
            f"the KUKA status changes from {int(m.status[i - 1])} to {int(m.status[i])} at "
            f"sample {sid[i]}: a LIN motion keeps its status, so the path crosses a singularity"),
            ln))
    tt = np.r_[False, both & (m.turn[1:] != m.turn[:-1])]
    for ln, ix in _grouped(tt, line):
        i = int(ix[0])
        flipped = int(m.turn[i - 1]) ^ int(m.turn[i])
        axes = ", ".join(names[k] for k in range(6) if flipped >> k & 1)
        findings.append(Finding("turn_change", (
            f"turn changes from {int(m.turn[i - 1])} to {int(m.turn[i])} at sample {sid[i]} "
            f"({axes} crossing 0 deg; a LIN motion follows it continuously)"), ln,
            severity="warning"))
    # joint speeds over reachable stretches
    dt = sample_times_s(p_cmd_mm, vel_mm_s)
    dt = np.where(np.r_[False, both], dt, 0.0)
    findings += joint_speed_findings(ik.axes_rad, dt, robot.description.axes_max_speed_rad_s,
                                     line, names, limits.speed_fraction, sid)
    findings.sort(key=lambda f: (f.line if f.line is not None else -1, f.kind, f.message))
    return findings, m


def path_speed_mm_s(kind: np.ndarray, feed_mm_min: np.ndarray,
                    rapid_mm_s: float) -> np.ndarray:
    """Path speed (mm/s) of the move ending at each sample: the feed, rapids (and the
    start) at ``rapid_mm_s``."""
    v = np.where(kind == KIND_FEED, feed_mm_min / 60.0, rapid_mm_s)
    return np.where(np.isfinite(v) & (v > 0), v, rapid_mm_s)


# ----------------------------------------------------------------------------------------
# the whole stage
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CompensationResult:
    """The compensated path (workpiece frame and axes) and its check."""

    path: SimulatedPath
    tcp_comp_mm: np.ndarray
    workpiece_R_tool_comp: np.ndarray
    rot_comp_rad: np.ndarray  # rotation vector of R_comp @ R_ideal^T, workpiece axes
    residual_mm: np.ndarray
    residual_rot_rad: np.ndarray
    axes_rad: np.ndarray
    status: np.ndarray
    turn: np.ndarray
    vel_mm_s: np.ndarray
    iterations: tuple[IterationRecord, ...]
    converged: bool
    findings: tuple[Finding, ...]

    @property
    def errors(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity == "error")


def robot_deflection_model(robot: RobotModel, path: SimulatedPath) -> Callable:
    """The deflection model of the module doc: ``d_sim + [C(q(c)) - C(q_ideal)] @ w`` for
    commanded poses c (workpiece frame), q(c) tracked from the ideal axis angles, ``w`` the
    simulated mean force and (when the simulation gives it) moment about the TCP. Returns
    ``deflect(p, R) -> (dp, drot)`` and records the last IK in ``deflect.last_ik``."""
    W = path.world_T_workpiece
    wR = W[:3, :3]
    F_world = path.force_N @ wR.T
    wrench = np.concatenate([F_world, path.moment @ wR.T], axis=1)
    q0 = robot.q_from_axes(path.axes_rad)
    d0_world = robot.deflection_batch(q0, wrench) if len(q0) else np.zeros((0, 6))
    state: dict = {"guess": path.axes_rad.copy()}

    def deflect(p_wp: np.ndarray, R_wp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = np.empty((len(p_wp), 4, 4))
        T[:, :3, :3] = wR[None] @ R_wp
        T[:, :3, 3] = p_wp @ wR.T + W[:3, 3]
        T[:, 3] = [0.0, 0.0, 0.0, 1.0]
        ik = track_ik(robot, T, state["guess"])
        state["ik"] = ik
        axes = np.where(ik.reachable[:, None], ik.axes_rad, path.axes_rad)
        state["guess"] = axes
        d_world = robot.deflection_batch(robot.q_from_axes(axes), wrench) - d0_world
        d_world[~ik.reachable] = 0.0
        dp = path.deflection_mm + d_world[:, :3] @ wR
        dr = path.deflection_rot_rad + d_world[:, 3:] @ wR
        return dp, dr

    deflect.state = state  # type: ignore[attr-defined]
    return deflect


def compensate(robot: RobotModel, path: SimulatedPath, *, iterations: int = 0,
               tol_mm: float = 1e-3, tol_rad: float = 1e-6,
               limits: SafetyLimits = SafetyLimits(),
               rapid_mm_s: float = 500.0) -> CompensationResult:
    """Eq. 11 on the simulated path, ``iterations`` further corrections with the robot's
    compliance at the commanded poses (module doc), and the check of every compensated
    pose. Findings are returned, not raised: the caller refuses the job on errors."""
    deflect = robot_deflection_model(robot, path)
    it = iterate_compensation(path.position_mm, path.workpiece_R_tool, path.deflection_mm,
                              path.deflection_rot_rad, deflect, iterations=iterations,
                              tol_mm=tol_mm, tol_rad=tol_rad)
    ik: PathIK = deflect.state["ik"]  # type: ignore[attr-defined]
    vel = path_speed_mm_s(path.kind, path.feed_mm_min, rapid_mm_s)
    findings, m = check_path(robot, ik, path.line, vel, it.p_cmd_mm, limits)
    rot = log_rotation(it.R_cmd @ np.transpose(path.workpiece_R_tool, (0, 2, 1)))
    return CompensationResult(
        path=path, tcp_comp_mm=it.p_cmd_mm, workpiece_R_tool_comp=it.R_cmd, rot_comp_rad=rot,
        residual_mm=it.residual_mm, residual_rot_rad=it.residual_rot_rad,
        axes_rad=ik.axes_rad, status=m.status, turn=m.turn, vel_mm_s=vel,
        iterations=it.history, converged=it.converged, findings=tuple(findings))


def path_from_arrays(arrays: dict, robot: RobotModel, *, source: str = "simulation",
                     tol_mm: float = 1e-3) -> SimulatedPath:
    """Validate the arrays of a ``simulation.npz`` (docs/artefacts.md) and build the
    path. The ideal orientation is the forward kinematics of ``axes_deg``; it must put the
    tool tip at ``world_T_workpiece @ tcp_ideal_mm`` (within ``tol_mm``) and its working
    direction along ``-tool_axis``, or the simulation was made with another robot or tool
    length. Raises :class:`robomill.errors.InputError` naming the field."""
    from robomill.errors import InputError

    need = ("path_s_mm", "tcp_ideal_mm", "tool_axis", "axes_deg", "force_mean_N",
            "deflection_mm", "deflection_rot_rad", "move_index", "line", "feed_mm_min",
            "spindle_rpm", "world_T_workpiece")
    missing = [k for k in need if k not in arrays]
    if missing:
        raise InputError(f"missing arrays {missing}", file=source)
    s = np.asarray(arrays["path_s_mm"], dtype=np.float64)
    P = len(s)
    if P < 2:
        raise InputError(f"{P} path samples; at least 2 are needed", file=source)
    shapes = {"tcp_ideal_mm": (P, 3), "tool_axis": (P, 3), "axes_deg": (P, 6),
              "force_mean_N": (P, 3), "deflection_mm": (P, 3), "deflection_rot_rad": (P, 3),
              "move_index": (P,), "line": (P,), "feed_mm_min": (P,), "spindle_rpm": (P,),
              "world_T_workpiece": (4, 4)}
    for k, shp in shapes.items():
        if np.shape(arrays[k]) != shp:
            raise InputError(f"array {k} has shape {np.shape(arrays[k])}", file=source,
                             expected=str(shp))
    for k in ("path_s_mm", "tcp_ideal_mm", "tool_axis", "axes_deg", "force_mean_N",
              "deflection_mm", "deflection_rot_rad", "world_T_workpiece"):
        a = np.asarray(arrays[k], dtype=np.float64)
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise InputError(f"array {k} is not finite at {tuple(int(x) for x in bad)}",
                             file=source)
    if np.any(np.diff(s) < 0):
        i = int(np.flatnonzero(np.diff(s) < 0)[0]) + 1
        raise InputError(f"path_s_mm decreases at sample {i}", file=source)
    move = np.asarray(arrays["move_index"]).astype(np.int64)
    if np.any(np.diff(move) < 0):
        raise InputError("move_index decreases along the path", file=source)
    W = np.asarray(arrays["world_T_workpiece"], dtype=np.float64)
    feed = np.asarray(arrays["feed_mm_min"], dtype=np.float64)
    moment = None
    if "moment_mean_Nmm" in arrays:
        moment = np.asarray(arrays["moment_mean_Nmm"], dtype=np.float64)
        if moment.shape != (P, 3) or not np.all(np.isfinite(moment)):
            raise InputError(f"array moment_mean_Nmm has shape {moment.shape} or is not "
                             "finite", file=source, expected=f"({P}, 3), finite")
    if "kind" in arrays:
        kind = np.asarray(arrays["kind"]).astype(np.int8)
    else:
        kind = np.where(np.isfinite(feed) & (feed > 0), KIND_FEED, KIND_RAPID).astype(np.int8)
        kind[0] = KIND_START  # sample 0 is the program's start point (sampling.py)
    axes = np.radians(np.asarray(arrays["axes_deg"], dtype=np.float64))
    pos = np.asarray(arrays["tcp_ideal_mm"], dtype=np.float64)
    tool_axis = np.asarray(arrays["tool_axis"], dtype=np.float64)
    T = robot.fk_batch(robot.q_from_axes(axes))
    wR = W[:3, :3]
    p_world = pos @ wR.T + W[:3, 3]
    err = np.linalg.norm(T[:, :3, 3] - p_world, axis=1)
    if err.max() > tol_mm:
        i = int(np.argmax(err))
        raise InputError(
            f"the ideal axis angles of sample {i} put the tool tip {err[i]:.4f} mm from "
            f"tcp_ideal_mm (robot model with tool length {robot.tool_length_mm:g} mm); the "
            "simulation was made with another robot or tool length (or a robot base that "
            "is not the world frame)", file=source)
    x_wp = np.einsum("ij,njk->nik", wR.T, T[:, :3, :3])[:, :, 0]
    cos = np.einsum("ni,ni->n", x_wp, -tool_axis / np.linalg.norm(tool_axis, axis=1,
                                                                  keepdims=True))
    if cos.min() < math.cos(1e-4):
        i = int(np.argmin(cos))
        raise InputError(f"the ideal axis angles of sample {i} do not point the tool along "
                         f"tool_axis (off by {math.degrees(math.acos(max(-1, cos[i]))):.3f}"
                         " deg)", file=source)
    R_wp = np.einsum("ij,njk->nik", wR.T, T[:, :3, :3])
    return SimulatedPath(
        s_mm=s, position_mm=pos, tool_axis=tool_axis, workpiece_R_tool=R_wp,
        deflection_mm=np.asarray(arrays["deflection_mm"], dtype=np.float64),
        deflection_rot_rad=np.asarray(arrays["deflection_rot_rad"], dtype=np.float64),
        force_N=np.asarray(arrays["force_mean_N"], dtype=np.float64), axes_rad=axes,
        move=move, line=np.asarray(arrays["line"]).astype(np.int64), kind=kind,
        feed_mm_min=feed, spindle_rpm=np.asarray(arrays["spindle_rpm"], dtype=np.float64),
        world_T_workpiece=W, moment_Nmm=moment)


__all__ = ["SimulatedPath", "SafetyLimits", "CompensationResult", "IterationRecord",
           "compensate", "compensate_pose", "iterate_compensation", "residual", "resample",
           "track_ik", "pose_measures", "check_path", "joint_speed_findings",
           "path_from_arrays", "path_speed_mm_s", "sample_times_s", "exp_rotation",
           "log_rotation", "tcp_jacobian_batch", "robot_deflection_model", "DEFAULT_STEP_MM"]
