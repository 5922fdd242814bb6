"""The coupled machine-process simulation along a whole toolpath (the paper's sections 4
and 5): voxel stock, engagement maps, flute-segment forces at 360 steps per revolution and
the static and dynamic TCP deflection of the flexible robot, the vibration velocity fed back
into the chip thickness.

Method (docs/simulate.md):

- The program runs at the designed spindle speed and feed (:func:`process.apply_design`),
  placed by ``world_T_workpiece`` with the spindle turned by ``tool_rotation_deg`` about the
  tool axis (:func:`robomill.robot.ik.tool_pose` in world axes).
- Poses are sampled every ``step_mm`` (0.3 mm); the axis angles follow from the inverse
  kinematics in one configuration along the whole path: the solution of the first pose with
  the largest joint-limit margin, then Newton steps from each pose to the next
  (:func:`track_ik`). C(q) = J_e K⁻¹ J_eᵀ at every sample.
- The stock is cut volume step by volume step (h/2 by default) and every step's engagement
  map drives the force kernel for the time steps that fall into it (1/(n * steps_per_rev)
  each), the spindle angle continuous.
- Dynamics: M_e ë + D ė + K_θ e = J_eᵀ w around the current pose, M_e = the elastic block of
  the CRBA mass matrix, modal damping ``damping_ratio``; the modal model is rebuilt where
  the pose has moved ``modal_update_mm`` or C(q) has changed by more than
  ``modal_update_rel`` (Frobenius norm) since the last one; each time step is an exact
  zero-order-hold step (robomill/robot/vibration.py), all inside one numba loop with the force
  kernel. Coupling: the regenerative chip (default): each flute segment's chip is the feed
  per tooth plus its normal component of u(t) − u(t − T), u the TCP twist displacement one
  tooth period T earlier (a ring buffer; the chip clipped at zero when the flute leaves the
  cut); ``chip="velocity"`` keeps the former model, u̇ T.
- ``reference=True`` replaces that loop with Pinocchio's forward dynamics (ABA) of the full
  model, stepped with RK4 (see :func:`robomill.simulate._reference`): slow, for checks.

Per sample: the mean force and moment over one revolution centred on the time the tool
passes the sample; the deflection = C(q)·(mean wrench) (static) plus the mean over that
revolution of the dynamic part (the modal response minus its quasi-static value
C_model·w(t)); the vibration = the peak-to-peak of the TCP displacement over that
revolution (largest over the workpiece axes).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from robomill.cutting import CuttingCoefficients, ForceModel, surface_predecessors
from robomill.errors import Finding, InputError, UnsafeJobError
from robomill.process import (Cutters, apply_design, coefficients_for, moment_table,
    resolve_cutters, step_path_s, stock_grid, window_mrr)
from robomill.robot import RobotModel, mass_matrix, modal_model, solve_ik, status_turn
from robomill.sampling import sample_path
from robomill.stock import DEFAULT_VOXEL_MM, EngagementConfig, VoxelGrid, plan_steps, run_steps
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START, Toolpath

from . import _kernels as SK

TWO_PI = 2.0 * math.pi
SIMULATION_VERSION = 2
"""Schema version of simulation.npz. 2: per-sample and per-revolution statistics and the
first engagement; the full time series only in simulation_series.npz (``--time-series``).
Version 1 held the full series and is refused as stale (:func:`read_simulation`)."""
CHIP_MODELS = ("regenerative", "one-period", "velocity")
UNSTABLE_MIN_MM = 0.05
"""A vibration (peak-to-peak over a revolution) above both this and the static deflection
is reported as self-excited (a warning finding)."""


@dataclass(frozen=True)
class SimulationOptions:
    """What the simulation resolves and how. None: the documented default."""

    voxel_mm: float = DEFAULT_VOXEL_MM
    steps_per_rev: int = 360
    step_mm: float = 0.3                 # pose samples along the path
    volume_step_mm: float | None = None  # default h/2 (robomill.stock.engagement)
    dynamics: bool = True
    coupling: bool = True                # the vibration feeds back into the chip
    chip: str = "regenerative"           # how: "regenerative" (against the surface the
                                         # earlier teeth left), "one-period" (u(t) - u(t - T)
                                         # only) or "velocity" (u'(t) T, the former model)
    reference: bool = False              # Pinocchio ABA instead of the modal loop
    damping_ratio: float | None = None   # default: the robot file's
    modal_update_mm: float = 5.0
    modal_update_rel: float = 0.02
    moments: bool = True                 # moment about the TCP in the time loop
    engagement: str = "length"

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Placement:
    """What the simulation takes from placement.json: the placement, the spindle's
    rotation about the tool axis, and optionally the robot base in the world (identity:
    world = base frame), the KUKA status and the first pose's axes that the placement
    chose (they select the inverse-kinematics configuration)."""

    world_T_workpiece: np.ndarray
    tool_rotation_deg: float = 0.0
    world_T_base: np.ndarray | None = None
    status: int | None = None
    first_axes_deg: tuple | None = None

    def base_T_workpiece(self) -> np.ndarray:
        W = np.asarray(self.world_T_workpiece, dtype=np.float64)
        if self.world_T_base is None:
            return W
        return np.linalg.inv(np.asarray(self.world_T_base, dtype=np.float64)) @ W


@dataclass
class SimulationResult:
    """``arrays`` as written to simulation.npz (docs/artefacts.md), ``summary`` the small
    figures, ``grid`` the machined stock, ``findings`` warnings for the report."""

    arrays: dict
    summary: dict
    grid: VoxelGrid
    findings: list = field(default_factory=list)
    warnings: tuple = ()
    timings_s: dict = field(default_factory=dict)  # wall time per phase (never written)
    cpu_timings_s: dict = field(default_factory=dict)  # CPU time per phase (never written)


def _lap(wall: dict, cpu: dict, name: str, start: tuple, now: tuple) -> None:
    wall[name] += now[0] - start[0]
    cpu[name] += now[1] - start[1]


# ----------------------------------------------------------------------------------------
# poses and inverse kinematics
# ----------------------------------------------------------------------------------------

def tool_poses(position_mm: np.ndarray, tool_axis: np.ndarray, spin_rad: float
               ) -> np.ndarray:
    """:func:`robomill.robot.ik.tool_pose` (default reference +X0, then +Z0, +Y0) for many poses:
    (P, 3), (P, 3) -> (P, 4, 4)."""
    p = np.asarray(position_mm, dtype=np.float64).reshape(-1, 3)
    k = np.asarray(tool_axis, dtype=np.float64).reshape(-1, 3)
    n = np.linalg.norm(k, axis=1)
    if not np.all((n > 0) & np.isfinite(n)):
        raise ValueError("tool axes must be non-zero finite vectors")
    x = -k / n[:, None]
    zr = np.full_like(x, np.nan)
    todo = np.ones(len(x), dtype=bool)
    for ref in (np.array([1.0, 0, 0]), np.array([0.0, 0, 1]), np.array([0.0, 1, 0])):
        z = ref - (x @ ref)[:, None] * x
        nz = np.linalg.norm(z, axis=1)
        take = todo & (nz > 1e-6)
        zr[take] = z[take] / nz[take, None]
        todo &= ~take
    y0 = np.cross(zr, x)
    c, sn = math.cos(spin_rad), math.sin(spin_rad)
    T = np.zeros((len(x), 4, 4))
    T[:, :3, 0] = x
    T[:, :3, 1] = c * y0 + sn * zr
    T[:, :3, 2] = -sn * y0 + c * zr
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


def tool_frames(axis: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """:func:`robomill.stock.engagement.tool_frame` for many rows: (K, 3), (K, 3) -> (K, 3, 3)."""
    z = np.asarray(axis, dtype=np.float64).reshape(-1, 3)
    z = z / np.linalg.norm(z, axis=1)[:, None]
    x = np.asarray(x_ref, dtype=np.float64).reshape(-1, 3)
    x = x - np.einsum("ij,ij->i", x, z)[:, None] * z
    nx = np.linalg.norm(x, axis=1)
    if not np.all(nx > 1e-9):
        raise ValueError("an x_ref is parallel to its tool axis")
    x = x / nx[:, None]
    return np.ascontiguousarray(np.stack([x, np.cross(z, x), z], axis=2))


def world_tool_poses(world_T_workpiece: np.ndarray, position_mm: np.ndarray,
                     tool_axis: np.ndarray, tool_rotation_deg: float) -> np.ndarray:
    """world_T_tool (P, 4, 4) of tool tips and axes given in the workpiece frame."""
    T = np.asarray(world_T_workpiece, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    pw = np.asarray(position_mm, dtype=np.float64) @ R.T + t
    aw = np.asarray(tool_axis, dtype=np.float64) @ R.T
    return tool_poses(pw, aw, math.radians(tool_rotation_deg))


_FK_BLOCK = 16384  # poses per block of track_ik's forward-kinematics check


def track_ik(robot: RobotModel, world_T_tool: np.ndarray, lines=None, *,
             status: int | None = None, first_axes_deg=None, max_jump_deg: float = 5.0,
             tol_mm: float = 1e-6, tol_rad: float = 1e-8) -> tuple[np.ndarray, list[Finding]]:
    """Model angles q (P, 6) along a sequence of TCP poses in one configuration.

    The first pose is solved with :func:`robomill.robot.ik.solve_ik`: the solution nearest to
    ``first_axes_deg`` (when given), else the one with the largest joint-limit margin among
    those of KUKA ``status`` (when given and available). Every pose is then solved for that
    status with the placement stage's analytic batch IK (:func:`robomill.place.placement.ik_batch`,
    each axis the copy continuous along the path), shifted by whole turns onto the first
    solution, and checked against the forward kinematics (``tol_mm``, ``tol_rad``).
    Findings: an unreachable pose, a pose outside the joint limits, a jump of an axis by
    more than ``max_jump_deg`` between samples (a singularity or a flip); q is NaN from
    the first unreachable pose on."""
    from robomill.place import ik_batch

    P = len(world_T_tool)
    q = np.full((P, 6), np.nan)
    findings: list[Finding] = []
    if P == 0:
        return q, findings

    def line(i):
        return None if lines is None else int(lines[i])

    res = solve_ik(robot, world_T_tool[0])
    if not res.reachable:
        findings.append(Finding("unreachable", f"the first pose is not reachable: {res.reason}",
                                line(0)))
        return q, findings
    sols = res.solutions
    if first_axes_deg is not None and np.all(np.isfinite(np.asarray(first_axes_deg, float))):
        best = res.closest(np.radians(np.asarray(first_axes_deg, dtype=np.float64)))
    else:
        if status is not None and any(s.status == status for s in sols):
            sols = tuple(s for s in sols if s.status == status)
        best = max(sols, key=lambda s: s.min_limit_margin_rad)
    axes, ok = ik_batch(robot, world_T_tool, best.status, continuous=True)
    bad = np.flatnonzero(~ok | ~np.all(np.isfinite(axes), axis=1))
    n_ok = int(bad[0]) if len(bad) else P
    if n_ok < P:
        findings.append(Finding("unreachable", f"pose {n_ok} of the path is out of reach in "
                                f"the configuration of the first pose (status "
                                f"{best.status:03b})", line(n_ok)))
    if n_ok == 0:
        return q, findings
    a = axes[:n_ok].copy()
    a += TWO_PI * np.round((best.axes_rad - a[0]) / TWO_PI)
    qq = robot.q_from_axes(a)
    # the forward-kinematics check in blocks: its temporaries (~400 B a pose) stay small on
    # a long path (the same numbers, pose by pose)
    dp = np.empty(n_ok)
    dr = np.empty(n_ok)
    for b0 in range(0, n_ok, _FK_BLOCK):
        b1 = min(b0 + _FK_BLOCK, n_ok)
        F = robot.fk_batch(qq[b0:b1])
        T = world_T_tool[b0:b1]
        dp[b0:b1] = np.abs(F[:, :3, 3] - T[:, :3, 3]).max(axis=1)
        dr[b0:b1] = np.abs(F[:, :3, :3] - T[:, :3, :3]).max(axis=(1, 2))
    wrong = np.flatnonzero((dp > tol_mm) | (dr > tol_rad * 10))
    if len(wrong):
        i = int(wrong[0])
        findings.append(Finding("unreachable", f"the inverse kinematics misses pose {i} by "
                                f"{dp[i]:.3g} mm", line(i)))
        n_ok = i
        qq = qq[:i]
        a = a[:i]
    q[:n_ok] = qq
    lo, hi = robot.axes_min_rad, robot.axes_max_rad
    out = np.flatnonzero(np.any((a < lo) | (a > hi), axis=1))
    if len(out):
        i = int(out[0])
        names = [ax.name for ax in robot.description.axes]
        which = [names[k] for k in range(6) if not lo[k] <= a[i, k] <= hi[k]]
        findings.append(Finding("joint_limit", f"{', '.join(which)} outside the limits at "
                                f"{len(out)} poses along the path (the first here)", line(i)))
    if n_ok > 1:
        jump = np.degrees(np.abs(np.diff(a, axis=0)).max(axis=1))
        j = np.flatnonzero(jump > max_jump_deg)
        if len(j):
            i = int(j[0]) + 1
            findings.append(Finding("singularity", f"an axis turns by {jump[i - 1]:.1f} deg "
                                    f"between two samples (a singularity or a configuration "
                                    f"flip)", line(i)))
    return q, findings


# ----------------------------------------------------------------------------------------
# modal models along the path
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ModalSchedule:
    """Modal models at some samples and their discretisations per time step length."""

    sample: np.ndarray     # (n_models,) sample index of each model's pose
    omega: np.ndarray      # (n_models, m)
    zeta: np.ndarray       # (n_models, m)
    b: np.ndarray          # (n_models, m, 6)
    transfer: np.ndarray   # (n_models, m, m): Phi_k^T M_k Phi_(k-1) (identity for k = 0)
    static_C: np.ndarray   # (n_models, 6, 6): sum b b^T / omega^2
    A: np.ndarray          # (n_models * n_dt, m, 2, 2)
    g: np.ndarray          # (n_models * n_dt, m, 2)
    dts: np.ndarray        # (n_dt,)


def update_samples(C, s_mm: np.ndarray, candidates: np.ndarray, every_mm: float, rel: float,
                   block: int = 8192) -> np.ndarray:
    """Greedy choice of model poses among ``candidates`` (sample indices in path order):
    the first, then every sample that is ``every_mm`` past the last chosen one or whose
    C differs from the last chosen one's by more than ``rel`` (Frobenius, relative).
    ``C``: the (P, 6, 6) compliances, or a function giving them for an index array (then
    asked ``block`` candidates at a time, never for all samples at once)."""
    get = C if callable(C) else (lambda idx: C[idx])
    out: list[int] = []
    Cj = None
    cand = np.asarray(candidates, dtype=np.int64)
    for a in range(0, len(cand), block):
        idx = cand[a:a + block]
        Cb = get(idx)
        for n, i in enumerate(idx):
            if not out:
                out.append(int(i))
                Cj = Cb[n].copy()
                continue
            j = out[-1]
            if s_mm[i] - s_mm[j] >= every_mm or (
                    np.linalg.norm(Cb[n] - Cj) > rel * np.linalg.norm(Cj)):
                out.append(int(i))
                Cj = Cb[n].copy()
    return np.array(out, dtype=np.int64)


def zoh_transition(omega: np.ndarray, zeta: np.ndarray, h: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold transition of underdamped modes over h, in closed form
    (what :func:`robomill.robot.vibration.discretise` computes with a matrix exponential per mode,
    ~1 ms each): A (m, 2, 2), g (m, 2) with [η, η̇]' = A [η, η̇] + g u."""
    w = np.asarray(omega, dtype=np.float64)
    z = np.asarray(zeta, dtype=np.float64)
    sig = z * w
    wd = w * np.sqrt(1.0 - z * z)
    e = np.exp(-sig * h)
    c = np.cos(wd * h)
    sn = np.sin(wd * h)
    A = np.empty((len(w), 2, 2))
    A[:, 0, 0] = e * (c + sig / wd * sn)
    A[:, 0, 1] = e * sn / wd
    A[:, 1, 0] = -e * w * w / wd * sn
    A[:, 1, 1] = e * (c - sig / wd * sn)
    g = np.empty((len(w), 2))
    g[:, 0] = (1.0 - A[:, 0, 0]) / (w * w)
    g[:, 1] = -A[:, 1, 0] / (w * w)
    return A, g


def _modal_model_at(robot: RobotModel, q_i: np.ndarray, zeta: float, dts: np.ndarray,
                    prev_phi: np.ndarray | None) -> tuple[tuple, np.ndarray]:
    """One modal model of :func:`modal_schedule` (its omega, zeta, b, transfer from the
    previous model's modes ``prev_phi``, static compliance, and its transitions A, g for
    each time step length of ``dts``) and its mode shapes (for the next model's transfer)."""
    ie = robot.elastic_index
    K = np.asarray(robot.stiffness_Nmm_per_rad, dtype=np.float64)
    M = mass_matrix(robot, q_i)[np.ix_(ie, ie)]
    Je = robot.elastic_jacobian(q_i)
    mm = modal_model(M, K, Je, zeta)
    tr = np.eye(len(K)) if prev_phi is None else mm.phi.T @ M @ prev_phi
    As, gs = [], []
    for h in dts:
        A, g = zoh_transition(mm.omega_rad_s, mm.zeta, float(h))
        As.append(A)
        gs.append(g)
    return (mm.omega_rad_s, mm.zeta, mm.b, tr, mm.static_compliance(), As, gs), mm.phi


def _stack_models(at: np.ndarray, models: list, dts: np.ndarray) -> ModalSchedule:
    """A :class:`ModalSchedule` of the models of :func:`_modal_model_at` at samples ``at``."""
    return ModalSchedule(np.asarray(at, np.int64), np.array([m[0] for m in models]),
                         np.array([m[1] for m in models]), np.array([m[2] for m in models]),
                         np.array([m[3] for m in models]), np.array([m[4] for m in models]),
                         np.ascontiguousarray(np.array([A for m in models for A in m[5]])),
                         np.ascontiguousarray(np.array([g for m in models for g in m[6]])),
                         np.asarray(dts, float))


def modal_schedule(robot: RobotModel, q: np.ndarray, at: np.ndarray, zeta: float,
                   dts: np.ndarray) -> ModalSchedule:
    """Modal models of the elastic coordinates at the samples ``at`` (see vibration.py)."""
    models, prev_phi = [], None
    for i in at:
        m, prev_phi = _modal_model_at(robot, q[i], zeta, dts, prev_phi)
        models.append(m)
    return _stack_models(at, models, dts)


class _ModalModels:
    """The modal models along the path built in path order, one piece of the program at a
    time (:meth:`schedule`): model g's transfer needs model g - 1's modes, so only the last
    model built is kept with its modes, and the static compliance of every model (for the
    per-sample results)."""

    def __init__(self, robot: RobotModel, q: np.ndarray, at: np.ndarray, zeta: float,
                 dts: np.ndarray) -> None:
        self.robot, self.q, self.at, self.zeta, self.dts = robot, q, at, zeta, dts
        self.built: dict = {}
        self.next = 0
        self.phi = None
        self.static_C: list = []

    def schedule(self, lo: int, hi: int) -> ModalSchedule:
        """The schedule of models lo .. hi (global indices; local index = global - lo).
        Models below ``lo`` are dropped: the loop never goes back."""
        for g in [g for g in self.built if g < lo]:
            del self.built[g]
        while self.next <= hi:
            g = self.next
            m, self.phi = _modal_model_at(self.robot, self.q[self.at[g]], self.zeta,
                                          self.dts, self.phi)
            self.static_C.append(m[4])
            if g >= lo:
                self.built[g] = m
            self.next += 1
        return _stack_models(self.at[lo:hi + 1], [self.built[g] for g in range(lo, hi + 1)],
                             self.dts)


# ----------------------------------------------------------------------------------------
# time steps of the volume steps
# ----------------------------------------------------------------------------------------

@dataclass
class _Runs:
    """Where :func:`force_step_counts` stands between two pieces of the program: the end
    of the last time step so far, and the run of time steps the last volume step belongs
    to (its start time and step length; ``open`` False when that step is not active)."""

    t_prev_end: float = 0.0
    open: bool = False
    t0: float = 0.0
    h: float = 0.0


def force_step_counts(t_start: np.ndarray, t_end: np.ndarray, dtf: np.ndarray,
                      active: np.ndarray, runs: _Runs | None = None):
    """Time steps per volume step. Within a run of consecutive active steps of the same
    step length ``dtf`` the time steps sit at ``t_run0 + i * dtf``; a step owns those in
    [t_start, t_end). Returns (n (K,), run start times t0 (K,), the index i of each step's
    first time step within its run (K,), gap before each step (K,): the time between the
    end of the previous run's last time step and this run's start, 0 inside a run).

    ``runs``: the state after the previous piece of the same program (updated here), so
    that the volume steps given piece by piece get the counts of the whole program."""
    st = _Runs() if runs is None else runs
    K = len(t_start)
    n = np.zeros(K, dtype=np.int64)
    run_t0 = np.zeros(K)
    first = np.zeros(K, dtype=np.int64)
    gap = np.zeros(K)
    act = np.asarray(active, dtype=bool)
    if K:
        # a run starts at an active step after an inactive one or a change of dtf, ends
        # before the next start or inactive step
        new = act & np.r_[True, ~act[:-1] | (dtf[1:] != dtf[:-1])]
        cont0 = bool(st.open and act[0] and dtf[0] == st.h)  # the previous piece's run
        new[0] = new[0] and not cont0
        stops = np.flatnonzero(new | ~act)
        heads = np.flatnonzero(new)
        for k in ([0] if cont0 else []) + heads.tolist():
            j = int(np.searchsorted(stops, k, side="right"))
            e = (int(stops[j]) if j < len(stops) else K) - 1
            cont = cont0 and k == 0
            t0 = st.t0 if cont else t_start[k]
            h = dtf[k]
            c0 = np.ceil((t_start[k:e + 1] - t0) / h - 1e-9).astype(np.int64)
            c1 = np.ceil((t_end[k:e + 1] - t0) / h - 1e-9).astype(np.int64)
            n[k:e + 1] = c1 - c0
            first[k:e + 1] = c0
            run_t0[k:e + 1] = t0
            if not cont:
                gap[k] = max(0.0, t0 - st.t_prev_end)
            st.t_prev_end = t0 + c1[-1] * h
            st.t0, st.h = t0, h
        st.open = bool(act[-1])
    return n, run_t0, first, gap


# ----------------------------------------------------------------------------------------
# the simulation, in named steps: the job and its poses, the time base, the modal models,
# the volume/force/dynamics loop, the per-sample results and the summary
# ----------------------------------------------------------------------------------------

class _Phases:
    """Wall and CPU time per phase (``SimulationResult.timings_s``; the benchmark reports
    them, the artefacts never do)."""

    NAMES = ("setup", "ik_compliance", "modal", "engagement", "time_loop", "post")

    def __init__(self) -> None:
        self.wall = dict.fromkeys(self.NAMES, 0.0)
        self.cpu = dict.fromkeys(self.NAMES, 0.0)
        self.start = self._now()

    @staticmethod
    def _now() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    def lap(self, name: str) -> None:
        """Charge the time since the last lap to ``name``."""
        now = self._now()
        _lap(self.wall, self.cpu, name, self.start, now)
        self.start = self._now()


@dataclass
class _Job:
    """The placed job: the program at the design's speed and feed, its cutter, material and
    stock, the pose samples with their axis angles and compliance."""

    tp: Toolpath
    cut: Cutters
    spec: object           # the CutterSpec of the program's tool
    coeffs: CuttingCoefficients
    cfg: EngagementConfig
    grid: VoxelGrid
    shape: object          # the tool's ToolShape
    zeta: float            # modal damping ratio
    smp: object            # PathSamples every step_mm
    W: np.ndarray          # base_T_workpiece
    q: np.ndarray          # (P, nq) model angles at the samples
    C: np.ndarray | None   # (P, 6, 6) compliance, world axes at the TCP (after the loop)
    findings: list
    robot: RobotModel

    def compliance(self, idx=None) -> np.ndarray:
        """C(q) at the samples ``idx`` (all: kept in ``C``), world axes at the TCP; the
        kernel computes each pose alone, so any subset gives the same numbers."""
        if idx is None:
            if self.C is None:
                self.C = self.robot.compliance_batch(self.q)
            return self.C
        return self.robot.compliance_batch(self.q[idx])

    @property
    def P(self) -> int:
        return len(self.smp)

    @property
    def R_w_p(self) -> np.ndarray:
        return self.W[:3, :3]


def _placed_job(toolpath: Toolpath, placement: Placement, robot: RobotModel,
                spindle_rpm: float | None, feed_mm_min: float | None, o: SimulationOptions,
                material, cutters: Cutters | None, ph: _Phases) -> _Job:
    """Check the options, apply the design, resolve the cutter, sample the path and solve
    the inverse kinematics and the compliance along it."""
    if int(o.steps_per_rev) != o.steps_per_rev or o.steps_per_rev < 4:
        raise InputError(f"steps per revolution {o.steps_per_rev} must be an integer >= 4")
    if not (o.voxel_mm > 0 and math.isfinite(o.voxel_mm)):
        raise InputError(f"voxel edge {o.voxel_mm} mm must be > 0")
    zeta = robot.description.damping_ratio if o.damping_ratio is None else float(o.damping_ratio)
    if o.dynamics and not 0.0 < zeta < 1.0:
        raise InputError(f"damping ratio {zeta} must be in (0, 1)")
    if o.chip not in CHIP_MODELS:
        raise InputError(f"chip model {o.chip!r} must be one of {', '.join(CHIP_MODELS)}")
    tp = apply_design(toolpath, spindle_rpm=spindle_rpm, feed_mm_min=feed_mm_min)
    cut = resolve_cutters(tp) if cutters is None else cutters
    used = sorted(set(int(x) for x in tp.tool_index if x >= 0))
    if len(used) > 1:
        raise InputError("programs with tool changes are not simulated yet (one tool per "
                         "program)", file=tp.source)
    spec = cut.specs[used[0] if used else 0]
    coeffs = coefficients_for(tp, material)
    cfg = EngagementConfig(volume_step_mm=o.volume_step_mm)
    grid = stock_grid(tp, o.voxel_mm)
    shape = spec.shape()

    smp = sample_path(tp, o.step_mm)
    W = placement.base_T_workpiece()  # robot base frame: the 'world' of the robot model
    T_wt = world_tool_poses(W, smp.position_mm, smp.tool_axis, placement.tool_rotation_deg)
    ph.lap("setup")
    q, findings = track_ik(robot, T_wt, smp.line, status=placement.status,
                           first_axes_deg=placement.first_axes_deg)
    errors = [f for f in findings if f.severity == "error"]
    if errors:
        raise UnsafeJobError("the placed toolpath cannot be run by the robot", errors)
    ph.lap("ik_compliance")
    # C(q) (P, 6, 6, world axes at the TCP) is made when the per-sample results need it
    # (_Job.compliance), not held through the loop: 288 B per sample
    return _Job(tp, cut, spec, coeffs, cfg, grid, shape, zeta, smp, W, q, None, findings,
                robot)


@dataclass
class _TimeBase:
    """The volume steps of one piece of the program and the force time steps inside them,
    with each step's tool frame and velocities (indices from 0 in the piece; ``t_off`` is
    global: the index of each step's first force time step in the whole program)."""

    steps: object          # engagement.plan_steps (``move``: the whole program's point)
    s_step: np.ndarray     # (K,) path length at each volume step
    t_end: np.ndarray      # (K,) program time at each step's end, s
    active: np.ndarray     # (K,) cutting steps (feed, spindle on)
    dtf_k: np.ndarray      # (K,) force time step, s (0 where not active)
    n_force: np.ndarray    # (K,) force time steps in each volume step
    gap: np.ndarray
    t_off: np.ndarray      # (K,) index of each step's first force time step
    run_t0: np.ndarray     # (K,) start time of the run of time steps a step belongs to
    first: np.ndarray      # (K,) index of the step's first time step within its run
    R_w_p: np.ndarray      # world_R_workpiece
    dt_chip: np.ndarray    # (K,) tooth period, s
    dt_idx: np.ndarray     # (K,) index of each step's dtf in the program's dts

    @property
    def K(self) -> int:
        return len(self.steps)

    def frames(self, k0: int, k1: int) -> tuple[np.ndarray, ...]:
        """world_R_tool, workpiece_R_tool (k, 3, 3), the tool's velocity (mm/s) and angular
        velocity (rad/s) in tool axes (k, 3) of volume steps k0 .. k1 - 1 (made per chunk:
        held for all steps they were 200 bytes per step)."""
        st = self.steps
        R_pt = tool_frames(st.axis1[k0:k1], st.x_ref[k0:k1]) if k1 > k0 else \
            np.zeros((0, 3, 3))
        R_wt = np.ascontiguousarray(np.einsum("ij,kjl->kil", self.R_w_p, R_pt))
        R_pt = np.ascontiguousarray(R_pt)
        v = np.ascontiguousarray(np.einsum("kji,kj->ki", R_pt, st.velocity_mm_s[k0:k1]))
        w = np.ascontiguousarray(np.einsum("kji,kj->ki", R_pt, st.omega_rad_s[k0:k1]))
        return R_wt, R_pt, v, w

    def times(self, k0: int, k1: int) -> np.ndarray:
        """The time of every force time step of volume steps k0 .. k1 - 1 (never all T at
        once: a long job has 1e8 of them)."""
        n = self.n_force[k0:k1]
        m = int(n.sum())
        if m == 0:
            return np.zeros(0)
        own = np.repeat(np.arange(k0, k1), n)
        j = np.arange(m) - (self.t_off[own] - self.t_off[k0])
        return self.run_t0[own] + (self.first[own] + j) * self.dtf_k[own]


PIECE_STEPS = 1 << 15
"""Volume steps per piece of the program, about (:func:`move_pieces`): the volume steps,
their time base and the modal models are planned and held for one piece of moves at a
time, the stock, the modal state and the statistics carried over (docs/simulate.md,
"Memory"). A single move longer than this is one piece of its own."""


def move_pieces(tp: Toolpath, step_mm: float, lever_mm: float,
                piece_steps: int | None = PIECE_STEPS) -> list[tuple[int, int]]:
    """The program's moves (points 1 .. n - 1; move i ends at point i) in consecutive
    ranges [a, b) of about ``piece_steps`` volume steps each (estimated as
    :func:`robomill.stock.plan_steps` counts them: a feed move per ``step_mm`` of its tip
    travel or of its axis' turn times ``lever_mm``, a rapid one step). None: one piece."""
    n = len(tp)
    if piece_steps is not None and not piece_steps >= 1:
        raise ValueError(f"volume steps per piece must be >= 1, not {piece_steps}")
    if piece_steps is None or n < 3:
        return [(1, max(n, 1))]
    seg = tp.segment_lengths_mm()[1:]
    a = tp.tool_axis / np.linalg.norm(tp.tool_axis, axis=1, keepdims=True)
    th = np.arccos(np.clip(np.einsum("ij,ij->i", a[:-1], a[1:]), -1.0, 1.0))
    disp = np.maximum(seg, th * lever_mm)
    rapid = (tp.kind[1:] == KIND_RAPID) | ~np.isfinite(tp.feed_mm_min[1:])
    est = np.where(rapid & (th <= 1e-12), 1.0, np.ceil(disp / step_mm))
    est[tp.kind[1:] == KIND_START] = 0.0
    c = np.cumsum(est)
    out, a0, base = [], 1, 0.0
    while True:
        j = int(np.searchsorted(c, base + piece_steps, side="left"))
        b = j + 2  # move j + 1 is the last of this piece
        if b >= n:
            out.append((a0, n))
            return out
        out.append((a0, b))
        a0, base = b, float(c[j])


_POINT_FIELDS = ("position_mm", "tool_axis", "kind", "feed_mm_min", "spindle_rpm",
                 "spindle_dir", "tool_index", "line", "origin")


def piece_program(tp: Toolpath, a: int, b: int) -> Toolpath:
    """The moves a .. b - 1 of ``tp`` as a program of their own (its points a - 1 .. b - 1;
    ``tp`` itself when that is all of it): a piece of :func:`move_pieces`."""
    return tp if (a == 1 and b >= len(tp)) else dataclasses.replace(
        tp, **{f: getattr(tp, f)[a - 1:b] for f in _POINT_FIELDS})


def _plan_piece(job: _Job, a: int, b: int):
    """The volume steps of moves a .. b - 1 (:func:`robomill.stock.plan_steps` of the
    points a - 1 .. b - 1: each move is planned alone, so these are the whole program's
    steps of those moves), ``move`` numbered in the whole program."""
    sub = piece_program(job.tp, a, b)
    steps = plan_steps(sub, job.cfg.step_mm(job.grid.voxel_mm), [job.shape.flute_length_mm],
                       job.cfg.rapid_mm_min)
    if a > 1:
        steps = dataclasses.replace(steps, move=steps.move + (a - 1))
    return steps


def _piece_times(job: _Job, o: SimulationOptions, steps, t_prev: float, runs: _Runs):
    """Per volume step of a piece: path length, end time (the program's, from ``t_prev``
    at the end of the previous piece: the same additions as over the whole program),
    whether it cuts, its force time step and the time steps of :func:`force_step_counts`
    (``runs`` carried over). Refuses a counterclockwise spindle where it cuts."""
    tp = job.tp
    s_step = step_path_s(tp, steps)
    t_end = np.cumsum(np.r_[t_prev, steps.dt_s])[1:]
    t_start = t_end - steps.dt_s
    rpm_k = tp.spindle_rpm[steps.move]
    dir_k = tp.spindle_dir[steps.move]
    active = steps.feed & (rpm_k > 0)
    if np.any(active & (dir_k < 0)):
        k = int(np.flatnonzero(active & (dir_k < 0))[0])
        raise InputError("counterclockwise spindle (CCLW, M04) is not supported by the force "
                         "model (right-hand cut, M03)", file=tp.source,
                         line=int(tp.line[steps.move[k]]))
    with np.errstate(divide="ignore"):
        dtf_k = np.where(active, 60.0 / (np.maximum(rpm_k, 1e-300) * o.steps_per_rev), 0.0)
    n_force, run_t0, first, gap = force_step_counts(t_start, t_end, dtf_k, active, runs)
    return s_step, t_end, active, dtf_k, rpm_k, n_force, run_t0, first, gap


@dataclass
class _Program:
    """What the loop needs of the whole program's volume steps, made by a first pass over
    the pieces (:func:`_program_steps`): 50 bytes per volume step instead of the plan's
    ~300 (docs/simulate.md, "Memory"). ``removed`` is filled by the loop."""

    pieces: list           # (a, b, k0): moves a .. b - 1, their first volume step k0
    s_step: np.ndarray     # (K,)
    t_end: np.ndarray      # (K,)
    dt_s: np.ndarray       # (K,)
    feed: np.ndarray       # (K,) bool
    active: np.ndarray     # (K,) bool
    n_force: np.ndarray    # (K,)
    dtf_k: np.ndarray      # (K,)
    removed: np.ndarray    # (K,) mm^3
    dts: np.ndarray        # the distinct force time steps
    chunk_force_max: int   # most force time steps in one chunk of CHUNK_STEPS
    sample_step_t: np.ndarray  # (P,) time at which the tool passes each sample
    T_total: int = 0       # force time steps in all

    @property
    def K(self) -> int:
        return len(self.s_step)

    def release_steps(self) -> None:
        """Drop the per-step arrays (once the per-sample results and the summary are made)."""
        for k in ("s_step", "t_end", "dt_s", "feed", "active", "n_force", "dtf_k", "removed"):
            setattr(self, k, None)


def _program_steps(job: _Job, o: SimulationOptions, piece_steps: int | None) -> _Program:
    """The first pass: every piece planned, its per-step figures kept, the plan dropped."""
    pieces = move_pieces(job.tp, job.cfg.step_mm(job.grid.voxel_mm),
                         job.shape.flute_length_mm, None if o.reference else piece_steps)
    keep = ("s_step", "t_end", "dt_s", "feed", "active", "n_force", "dtf_k")
    parts: dict = {k: [] for k in keep}
    runs, t_prev, k0, chunk_max, out = _Runs(), 0.0, 0, 0, []
    for a, b in pieces:
        steps = _plan_piece(job, a, b)
        s_step, t_end, active, dtf_k, _, n_force, *_ = _piece_times(job, o, steps, t_prev,
                                                                     runs)
        for k, v in zip(keep, (s_step, t_end, steps.dt_s, steps.feed, active, n_force, dtf_k)):
            parts[k].append(v)
        if len(steps):
            t_prev = float(t_end[-1])
            chunk_max = max(chunk_max, max(int(n_force[i:i + CHUNK_STEPS].sum())
                                           for i in range(0, len(steps), CHUNK_STEPS)))
        out.append((a, b, k0))
        k0 += len(steps)
    cat = {}
    for k in keep:  # one field at a time: the pieces' parts freed as they are joined
        cat[k] = np.concatenate(parts.pop(k)) if k0 else np.zeros(0)
    cat["feed"] = cat["feed"].astype(bool)
    cat["active"] = cat["active"].astype(bool)
    cat["n_force"] = cat["n_force"].astype(np.int64)
    act = cat["active"]
    dts = np.unique(cat["dtf_k"][act]) if np.any(act) else np.array([1e-4])
    smp = job.smp
    sample_step_t = np.interp(smp.s_mm, cat["s_step"], cat["t_end"]) if k0 else \
        np.zeros(len(smp))
    return _Program(out, **cat, removed=np.zeros(k0), dts=dts, chunk_force_max=chunk_max,
                    sample_step_t=sample_step_t, T_total=int(cat["n_force"].sum()))


def _time_base(job: _Job, o: SimulationOptions, prog: _Program, steps, k0: int,
               runs: _Runs) -> _TimeBase:
    """The time base of the piece whose volume steps ``steps`` start at the program's
    volume step ``k0`` (``runs``: :func:`force_step_counts`' state after the pieces before)."""
    t_prev = float(prog.t_end[k0 - 1]) if k0 else 0.0
    s_step, t_end, active, dtf_k, rpm_k, n_force, run_t0, first, gap = _piece_times(
        job, o, steps, t_prev, runs)
    g0 = int(prog.n_force[:k0].sum()) if k0 else 0
    t_off = g0 + np.r_[0, np.cumsum(n_force)[:-1]] if len(steps) else np.zeros(0, np.int64)
    dt_chip = np.where(active, 60.0 / (np.maximum(rpm_k, 1e-300) * job.spec.flutes), 0.0)
    dt_idx = np.searchsorted(prog.dts, dtf_k).clip(0, len(prog.dts) - 1)
    return _TimeBase(steps, s_step, t_end, active, dtf_k, n_force, gap, t_off, run_t0, first,
                     np.ascontiguousarray(job.R_w_p), dt_chip, dt_idx)


def _model_samples(job: _Job, o: SimulationOptions) -> np.ndarray:
    """The samples whose poses get a modal model (:func:`update_samples` over the feed
    samples)."""
    smp = job.smp
    cand = np.flatnonzero(smp.kind == KIND_FEED)
    if len(cand) == 0:
        cand = np.arange(min(job.P, 1))
    return update_samples(job.compliance, smp.s_mm, cand, o.modal_update_mm,
                          o.modal_update_rel)


def _piece_models(job: _Job, tb: _TimeBase, at: np.ndarray, last: int) -> np.ndarray:
    """The model each volume step of a piece uses (global index): the last model whose pose
    it has reached, never going back (``last``: the model of the previous piece's last
    step, 0 at the start)."""
    mk = np.clip(np.searchsorted(job.smp.s_mm[at], tb.s_step, side="right") - 1, 0,
                 len(at) - 1).astype(np.int64)
    return np.maximum.accumulate(np.r_[np.int64(last), mk])[1:] if len(mk) else mk


CHUNK_STEPS = 256
"""Volume steps per engagement chunk (:func:`robomill.stock.run_steps`): the time steps of
one chunk are all that is ever held of the 360-per-revolution series."""
EXCERPT_STEPS = 1 << 16
"""Time steps of the first engagement kept at full resolution at its entry and at its exit
(the report's zooms, the paper's Fig. 5)."""
ENGAGED_REL = 0.05
"""The first engagement: |F| above this share of its running peak, gaps of at most two
revolutions bridged."""


class _FirstEngagement:
    """The full-resolution force at the entry into and the exit from the first engagement,
    found while streaming: it starts at the first time step with a force, goes on while a
    step with |F| above ENGAGED_REL of the running peak follows within two revolutions
    (a jump of the time axis over a rapid ends it too); kept: its first and its last
    EXCERPT_STEPS time steps."""

    def __init__(self, keep: int | None = None) -> None:
        self.keep = EXCERPT_STEPS if keep is None else int(keep)
        self.state = 0           # 0 before, 1 in it, 2 over
        self.peak = 0.0
        self.last_on = math.nan
        self.gap = 0.0
        self.t_entry = math.nan
        self.head: list = []
        self.head_n = 0
        self.tail: list = []
        self.tail_n = 0

    def _keep(self, g: np.ndarray, t: np.ndarray, F: np.ndarray) -> None:
        if len(t) == 0:
            return
        if self.head_n < self.keep:
            n = min(len(t), self.keep - self.head_n)
            self.head.append((g[:n].copy(), t[:n].copy(), F[:n].copy()))
            self.head_n += n
        self.tail.append((g.copy(), t.copy(), F.copy()))
        self.tail_n += len(t)
        while self.tail_n - len(self.tail[0][0]) >= self.keep:
            self.tail_n -= len(self.tail.pop(0)[0])

    def add(self, g0: int, t: np.ndarray, F: np.ndarray, rev_s: float) -> None:
        if self.state == 2 or len(t) == 0:
            return
        mag = np.sqrt(np.einsum("ij,ij->i", F, F))
        start = 0
        if self.state == 0:
            nz = np.flatnonzero(mag > 0.0)
            if len(nz) == 0:
                return
            start = int(nz[0])
            self.state, self.t_entry, self.last_on = 1, float(t[start]), float(t[start])
            self.gap = 2.0 * rev_s
        mg, tt = mag[start:], t[start:]
        run = np.maximum(self.peak, np.maximum.accumulate(mg))
        on = np.flatnonzero(mg > ENGAGED_REL * run)
        last_on = self.last_on
        if len(on):  # the last step above the threshold before a pause longer than gap
            ton = tt[on]
            prev = np.r_[self.last_on, ton[:-1]]
            jump = np.flatnonzero(ton - prev > self.gap)
            last_on = float(prev[jump[0]]) if len(jump) else float(ton[-1])
        # it ends at the first step after that pause, wherever the chunks of steps begin
        past = np.flatnonzero(tt > last_on + self.gap)
        end = int(past[0]) if len(past) else None
        stop = len(tt) if end is None else end
        g = g0 + start + np.arange(stop)
        self._keep(g, tt[:stop], F[start:start + stop])
        self.peak = float(run[stop - 1]) if stop else self.peak
        self.last_on = last_on
        if end is not None:
            self.state = 2

    def arrays(self) -> dict:
        if self.state == 0:
            return {"engagement_step": np.zeros(0, np.int64),
                    "engagement_time_s": np.zeros(0),
                    "engagement_force_N": np.zeros((0, 3), np.float32),
                    "first_engagement_s": np.zeros(0)}
        # the first and the last `keep` steps (the tail holds whole chunks: trimmed, so
        # that the excerpt does not depend on where the chunks begin)
        cols = [np.concatenate([np.concatenate([p[i] for p in part])[sl] for part, sl in
                                ((self.head, slice(None)), (self.tail, slice(-self.keep, None)))])
                for i in range(3)]
        g, first = np.unique(cols[0], return_index=True)
        t, F = cols[1][first], cols[2][first]
        return {"engagement_step": g.astype(np.int64), "engagement_time_s": t,
                "engagement_force_N": F.astype(np.float32),
                "first_engagement_s": np.array([self.t_entry, self.last_on])}


def _rows_times(X: np.ndarray, A: np.ndarray) -> np.ndarray:
    """X @ A for X (n, 3), A (3, 3), each row computed alone with the same three products
    and two additions (a BLAS product may round a row differently depending on how many
    rows it is given: the time steps come in chunks that differ with the pieces)."""
    return X[:, 0:1] * A[0] + X[:, 1:2] * A[1] + X[:, 2:3] * A[2]


class _Stats:
    """What the simulation keeps of its time steps, computed chunk by chunk as the loop
    makes them (docs/simulate.md, "Memory"): per pose sample the sums and extremes over the
    revolution centred on it (the windows of :func:`_per_sample`), per revolution (blocks
    of steps_per_rev consecutive time steps) the force's mean, minimum, maximum and peak
    magnitude, the mean moment and the extremes of the TCP displacement, and the first
    engagement at full resolution. A window's sum runs over its time steps in order, so it
    is the same number as a sum over the whole series. ``revolutions=False``: the
    per-revolution rows and the first engagement are not kept (only the peak force)."""

    def __init__(self, job: _Job, tb: _Program, o: SimulationOptions,
                 revolutions: bool = True) -> None:
        smp, P = job.smp, job.P
        self.job, self.tb, self.o = job, tb, o
        rev_s = np.where(smp.spindle_rpm > 0, 60.0 / np.maximum(smp.spindle_rpm, 1e-300), 0.0)
        self.x_lo = tb.sample_step_t - 0.5 * rev_s
        self.x_hi = tb.sample_step_t + 0.5 * rev_s
        self.by_lo = np.argsort(self.x_lo, kind="stable")
        self.by_hi = np.argsort(self.x_hi, kind="stable")
        self.lo_sorted, self.hi_sorted = self.x_lo[self.by_lo], self.x_hi[self.by_hi]
        self.jl = self.jh = self.ia = 0
        self.lo = np.full(P, tb.T_total, np.int64)   # first step of each window
        self.hi = np.full(P, tb.T_total, np.int64)   # one past its last
        self.F = np.zeros((P, 3))
        self.M = np.zeros((P, 3))
        self.U = np.zeros((P, 6))
        self.u_min = np.full((P, 3), np.inf)
        self.u_max = np.full((P, 3), -np.inf)
        spr = int(o.steps_per_rev)
        R = -(-tb.T_total // spr)
        self.spr, self.R, self.keep_rev = spr, R, revolutions
        Rk = R if revolutions else 0
        self.r_t = np.zeros((Rk, 2))
        # finished revolutions in float32 (their artefact dtype); the float64 sums and
        # extremes only for the revolutions of the current chunk, the last one carried
        # over while it is not complete
        self.rev = {k: np.zeros((Rk, 3) if k != "peak" else Rk, np.float32)
                    for k in ("f", "fmin", "fmax", "peak", "m", "umin", "umax")}
        self.open_r = -1
        self.open_row: dict | None = None
        self.peak64 = 0.0
        self.first = _FirstEngagement()

    def displacement(self, t: np.ndarray, F: np.ndarray, M: np.ndarray, u: np.ndarray
                     ) -> np.ndarray:
        """The TCP displacement of the time steps in workpiece axes: the modal response,
        or without dynamics C(q)·w(t) with the C of the nearest sample (in runs)."""
        R_w_p = self.job.R_w_p
        if self.o.dynamics:
            return _rows_times(u[:, :3], R_w_p)
        out = np.zeros((len(t), 3))
        if len(t) == 0:
            return out
        st = self.tb.sample_step_t
        near = np.clip(np.searchsorted(st, t), 0, max(len(st) - 1, 0))
        cuts = np.r_[0, np.flatnonzero(np.diff(near)) + 1, len(t)]
        C = self.job.compliance(near[cuts[:-1]])
        for n, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            Ct = C[n][:3]  # (3, 6)
            G_f = R_w_p.T @ Ct[:, :3] @ R_w_p
            G_m = R_w_p.T @ Ct[:, 3:] @ R_w_p
            out[a:b] = _rows_times(F[a:b], G_f.T) + _rows_times(M[a:b], G_m.T)
        return out

    def add(self, g0: int, t: np.ndarray, F: np.ndarray, M: np.ndarray, u: np.ndarray,
            u_p3: np.ndarray, rev_s: float) -> None:
        """The time steps g0 .. g0 + len(t) - 1 (times t, forces F, moments M in workpiece
        axes, the twist u in world axes, u_p3 the displacement in workpiece axes)."""
        m = len(t)
        if m == 0:
            return
        t_first, t_last = t[0], t[-1]
        # window bounds: a sample's first step is in the first chunk that reaches x_lo
        for x, xs, order, attr, out in (
                (self.x_lo, self.lo_sorted, self.by_lo, "jl", self.lo),
                (self.x_hi, self.hi_sorted, self.by_hi, "jh", self.hi)):
            j0 = getattr(self, attr)
            j1 = int(np.searchsorted(xs, t_last, side="right"))
            rows = order[j0:j1]
            out[rows] = g0 + np.searchsorted(t, x[rows], side="left")
            setattr(self, attr, j1)
        while self.ia < self.jl and self.x_hi[self.by_lo[self.ia]] <= t_first:
            self.ia += 1
        rows = self.by_lo[self.ia:self.jl]
        a = np.searchsorted(t, self.x_lo[rows], side="left")
        b = np.searchsorted(t, self.x_hi[rows], side="left")
        k = b > a
        rows, a, b = rows[k].astype(np.int64), a[k].astype(np.int64), b[k].astype(np.int64)
        if len(rows):
            SK.window_accumulate(a, b, rows, F, self.F)
            SK.window_accumulate(a, b, rows, M, self.M)
            if self.o.dynamics:
                SK.window_accumulate(a, b, rows, u, self.U)
            SK.window_minmax(a, b, rows, u_p3, self.u_min, self.u_max)
        self._revolutions(g0, F, M, u_p3)
        if not self.keep_rev:
            return
        g = g0 + np.arange(m)
        r = g // self.spr
        s0 = g % self.spr == 0
        s1 = (g % self.spr == self.spr - 1) | (g == self.tb.T_total - 1)
        self.r_t[r[s0], 0] = t[s0]
        self.r_t[r[s1], 1] = t[s1]
        self.first.add(g0, t, F, rev_s)

    def release_samples(self) -> None:
        """Drop the per-sample windows (once :func:`_per_sample` has read them)."""
        for k in ("x_lo", "x_hi", "by_lo", "by_hi", "lo_sorted", "hi_sorted", "lo", "hi", "F",
                  "M", "U", "u_min", "u_max"):
            setattr(self, k, None)

    @staticmethod
    def _rows(nr: int) -> dict:
        return {"n": np.zeros(nr, np.int64), "f": np.zeros((nr, 3)),
                "fmin": np.full((nr, 3), np.inf), "fmax": np.full((nr, 3), -np.inf),
                "peak": np.zeros(nr), "m": np.zeros((nr, 3)),
                "umin": np.full((nr, 3), np.inf), "umax": np.full((nr, 3), -np.inf)}

    def _revolutions(self, g0: int, F: np.ndarray, M: np.ndarray, U: np.ndarray) -> None:
        """Time steps g0 .. g0 + len(F) - 1 into their revolutions (blocks of spr steps):
        the float64 sums and extremes of :func:`SK.block_accumulate` in time order, a
        revolution begun in the previous chunk continued from its carried row; every
        revolution that is complete stored in float32 (as the artefact holds it)."""
        spr, m = self.spr, len(F)
        r0, r1 = g0 // spr, (g0 + m - 1) // spr
        acc = self._rows(r1 - r0 + 1)
        if self.open_r == r0:
            for k, v in self.open_row.items():
                acc[k][0] = v
        SK.block_accumulate(g0 - r0 * spr, spr, F, M, U, acc["n"], acc["f"], acc["fmin"],
                            acc["fmax"], acc["peak"], acc["m"], acc["umin"], acc["umax"])
        self.peak64 = max(self.peak64, float(acc["peak"].max()))
        end = g0 + m
        done = len(acc["n"]) if (end % spr == 0 or end >= self.tb.T_total) else \
            len(acc["n"]) - 1
        self._store(r0, acc, done)
        if done < len(acc["n"]):
            self.open_r, self.open_row = r1, {k: v[-1].copy() for k, v in acc.items()}
        else:
            self.open_r, self.open_row = -1, None

    def _store(self, r0: int, acc: dict, done: int) -> None:
        if not self.keep_rev:
            return
        f32 = np.float32
        n = np.maximum(acc["n"][:done], 1)[:, None]
        sl = slice(r0, r0 + done)
        self.rev["f"][sl] = (acc["f"][:done] / n).astype(f32)
        self.rev["m"][sl] = (acc["m"][:done] / n).astype(f32)
        for k in ("fmin", "fmax", "peak", "umin", "umax"):
            self.rev[k][sl] = acc[k][:done].astype(f32)

    def revolution_arrays(self) -> dict:
        if self.open_row is not None:  # not reached: the last chunk ends the last revolution
            self._store(self.open_r, {k: v[None] for k, v in self.open_row.items()}, 1)
            self.open_r, self.open_row = -1, None
        rv = self.rev
        return {
            "revolution_time_s": self.r_t,
            "revolution_force_mean_N": rv["f"],
            "revolution_force_min_N": rv["fmin"],
            "revolution_force_max_N": rv["fmax"],
            "revolution_force_peak_N": rv["peak"],
            "revolution_moment_mean_Nmm": rv["m"],
            "revolution_tcp_displacement_min_mm": rv["umin"],
            "revolution_tcp_displacement_max_mm": rv["umax"],
        }

    @property
    def peak_force_N(self) -> float:
        return self.peak64 if self.R else 0.0


def _series_sink(time_series):
    if time_series is True:
        from .series import MemorySeries
        return MemorySeries()
    return time_series or None


class _Loop:
    """The state of the volume/force/dynamics loop that one piece of the program hands to
    the next: the kernel's scratch and modal state, the regeneration buffer, the spindle
    angle (all mutated in place by the kernel), the run of force time steps, the current
    modal model (global index) and where each model starts."""

    def __init__(self, job: _Job, o: SimulationOptions, fm: ForceModel, n_s: int,
                 s_bins: np.ndarray, m: int) -> None:
        nf = job.spec.flutes
        self.eta = np.zeros(m)
        self.deta = np.zeros(m)
        self.tw = np.zeros(6)
        self.tv = np.zeros(6)
        self.state_i = np.zeros(SK.N_STATE_I, np.int64)
        self.state_f = np.zeros(1)
        self.delay = o.steps_per_rev / nf  # one tooth period in time steps
        self.hist = np.zeros((int(math.floor(self.delay)) + 2, 6))
        self.chip_mode = SK.CHIP_NONE
        if o.coupling and o.dynamics:
            self.chip_mode = {"regenerative": SK.CHIP_REGENERATIVE,
                              "one-period": SK.CHIP_ONE_PERIOD,
                              "velocity": SK.CHIP_VELOCITY}[o.chip]
        # the surface memory: each flute segment's unclipped chip over one tooth period
        nb_s = self.hist.shape[0] if self.chip_mode == SK.CHIP_REGENERATIVE else 1
        self.surface = dict(pred=surface_predecessors(fm._flute, nf),  # noqa: SLF001
                            surf_h=np.zeros((nb_s, len(fm.segments), 2)),
                            surf_t=np.full((nb_s, len(fm.segments)), -1, np.int64),
                            id_c=np.zeros(len(fm.segments), np.int64))
        self.runs = _Runs()
        self.n_capped = np.zeros(1, np.int64)  # segment chips capped at the cutter's radius
        self.model = 0                     # the current modal model, global index
        self.model_t: list = []            # first force time step of each model change
        self.model_g: list = []            # ... and that model
        self.idle_line = None              # first spindle-off feed step that removes stock
        self.scratch = dict(
            row_any=np.zeros(n_s, np.bool_), vt=np.zeros((1, 3)), vr=np.zeros((1, 3)),
            f1=np.zeros((1, 3)), tq1=np.zeros(1), fl1=np.zeros((1, nf, 3)),
            ph1=np.zeros(1), m1=np.zeros((1, 3)), wrench=np.zeros(6),
            tmp=np.zeros(m), seg_c=np.zeros_like(fm._seg),  # noqa: SLF001
            sb_c=np.zeros_like(s_bins), fl_c=np.zeros_like(fm._flute),  # noqa: SLF001
            r_seg=np.ascontiguousarray(fm.segments.r, dtype=np.float64),
            r_c=np.zeros((len(fm.segments), 3)),
            seg_force=np.zeros((1, len(fm.segments), 3)))

    def note_models(self, t_off: np.ndarray, mk: np.ndarray) -> None:
        """Record where the model changes in a piece (for :func:`_per_sample`)."""
        if not len(mk):
            return
        prev = np.r_[np.int64(-1 if not self.model_g else self.model_g[-1]), mk[:-1]]
        ch = np.flatnonzero(mk != prev)
        self.model_t.extend(t_off[ch].tolist())
        self.model_g.extend(mk[ch].tolist())


def _cut_along(robot: RobotModel, job: _Job, prog: _Program, o: SimulationOptions,
               progress: Callable[[float, float], None] | None, ph: _Phases,
               sink=None, modal: _ModalModels | None = None,
               revolutions: bool = True) -> tuple[_Stats, _Loop]:
    """The volume/force/dynamics loop: the stock cut volume step by volume step, each step's
    engagement map driving the force kernel and the modal dynamics for its time steps,
    one piece of moves after the other (the plan, time base and modal models of one piece
    at a time; the loop's state carried over: the same numbers as in one piece). The time
    steps of one chunk of volume steps live in buffers that the statistics (and the sink of
    the full series, when given) read before the next chunk overwrites them. Fills
    ``prog.removed``; returns the statistics and the loop's final state."""
    K, T_total, spec = prog.K, prog.T_total, job.spec
    fm = ForceModel(spec.segments(), job.coeffs, steps_per_rev=o.steps_per_rev,
                    ds_mm=job.cfg.s_step_mm, engagement=o.engagement)
    mseg = moment_table(fm)
    n_s = job.cfg.n_s(job.shape)
    s_bins = fm._s_bins(n_s)  # noqa: SLF001

    B = prog.chunk_force_max
    buf_force, buf_moment = np.zeros((B, 3)), np.zeros((B, 3))
    buf_phi, buf_u = np.zeros(B), np.zeros((B, 6))
    removed = prog.removed
    stats = _Stats(job, prog, o, revolutions)
    if sink is not None:
        sink.begin(T_total)
    m = modal.schedule(0, 0).omega.shape[1] if o.dynamics and K else 1
    lp = _Loop(job, o, fm, n_s, s_bins, m)
    chip_mode = lp.chip_mode
    total_s = float(prog.t_end[-1]) if K else 0.0
    act = np.flatnonzero(prog.n_force > 0)
    rev_s = float(prog.dtf_k[act[0]]) * o.steps_per_rev if len(act) else 0.0
    g0 = 0
    ph.lap("setup")
    for a, b, kg in prog.pieces:
        steps = _plan_piece(job, a, b)
        tb = _time_base(job, o, prog, steps, kg, lp.runs)
        if tb.K == 0:
            continue
        if o.dynamics:
            mk = _piece_models(job, tb, modal.at, lp.model)
            lo, hi = lp.model, int(mk[-1])
            ph.lap("setup")
            sched = modal.schedule(lo, hi)
            ph.lap("modal")
            lp.note_models(tb.t_off, mk)
            model_k = mk - lo
            A_all, g_all, b_all = sched.A, sched.g, np.ascontiguousarray(sched.b)
            om_all, ze_all = sched.omega, sched.zeta
            Tr_all = np.ascontiguousarray(sched.transfer)
        else:
            sched, lo = None, 0
            model_k = np.zeros(tb.K, np.int64)
            A_all = np.zeros((1, 1, 2, 2))
            g_all = np.zeros((1, 1, 2))
            b_all = np.zeros((1, 1, 6))
            om_all = np.ones((1, 1))
            ze_all = np.full((1, 1), 0.5)
            Tr_all = np.ones((1, 1, 1))
        tab_idx = (model_k * len(prog.dts) + tb.dt_idx).astype(np.int64)
        lp.state_i[SK.I_MODEL] = 0  # the piece's first model is the current one
        ref = None
        if o.reference:
            if not o.dynamics:
                raise InputError("--reference-dynamics needs the dynamics (drop "
                                 "--no-dynamics)")
            from ._reference import ReferenceDynamics
            ref = ReferenceDynamics(robot, job.q, prog.sample_step_t, job.zeta, sched, fm,
                                    mseg, job.coeffs, o.moments, o.coupling, chip=o.chip,
                                    delay=lp.delay, h_max=job.shape.radius_mm)
            ref.n_capped = lp.n_capped  # one count
        ph.lap("setup")
        for ch in run_steps(job.grid, job.shape, steps, job.cfg, chunk=CHUNK_STEPS):
            ph.lap("engagement")
            k0 = ch.first
            nk = ch.material.shape[0]
            c = slice(k0, k0 + nk)  # the chunk's volume steps, indexed from 0 in the kernels
            removed[kg + k0:kg + k0 + nk] = ch.stats.removed_mm3
            if lp.idle_line is None:
                idle = np.flatnonzero(steps.feed[c] & ~tb.active[c] & (ch.stats.removed_mm3 > 0))
                if len(idle):
                    lp.idle_line = int(job.tp.line[steps.move[k0 + int(idle[0])]])
            mt = int(tb.n_force[c].sum())
            F, M = buf_force[:mt], buf_moment[:mt]
            phi, u = buf_phi[:mt], buf_u[:mt]
            t = tb.times(k0, k0 + nk)
            lp.state_i[SK.I_T] = 0
            R_wt, R_pt, v_tool, w_tool = tb.frames(k0, k0 + nk)
            if ref is not None:
                ref.run_chunk(ch.material, 0, tb.n_force[c], R_wt, R_pt, v_tool, w_tool,
                              tb.dt_chip[c], tb.dtf_k[c], model_k[c], tb.gap[c], t,
                              tb.t_off[c] - g0, F, M, phi, u)
            else:
                SK.run_chunk(ch.material, 0, tb.n_force[c], R_wt, R_pt, v_tool, w_tool,
                             tb.dt_chip[c], tab_idx[c], model_k[c], tb.gap[c],
                             fm._seg, s_bins,  # noqa: SLF001
                             fm._flute, fm._coeffs, fm.h_min_mm, fm.ds_mm,  # noqa: SLF001
                             fm._mode, 2.0 * math.pi / o.steps_per_rev, o.moments,  # noqa: SLF001
                             A_all, g_all, b_all, om_all, ze_all, Tr_all, o.dynamics,
                             chip_mode, lp.delay, lp.hist, lp.state_i, lp.state_f, lp.eta,
                             lp.deta, lp.tw, lp.tv, buf_force, buf_moment, buf_phi, buf_u,
                             **lp.scratch, **lp.surface, h_max=job.shape.radius_mm,
                             n_capped=lp.n_capped, block=SK.CLASSIFY_BLOCK)
            ph.lap("time_loop")
            if mt:
                u_p3 = stats.displacement(t, F, M, u)
                stats.add(g0, t, F, M, u, u_p3, rev_s)
                if sink is not None:
                    sink.write({"time_s": t, "force_N": F, "moment_Nmm": M,
                                "spindle_angle_rad": phi, "tcp_displacement_mm": u_p3})
                g0 += mt
            ph.lap("post")
            if progress is not None:
                progress(float(prog.t_end[kg + min(tb.K, k0 + nk) - 1]), total_s)
        if o.dynamics:
            lp.model = lo + int(lp.state_i[SK.I_MODEL])
        # the piece's plan, time base, maps and models go before the next piece's come
        ch = steps = tb = sched = ref = model_k = tab_idx = None
        ph.lap("engagement")
    if sink is not None:
        sink.close()
    return stats, lp


SAMPLE_BLOCK = 8192
"""Samples per block where a per-sample 6 x 6 matrix is gathered (:func:`_per_sample`):
einsum computes each row alone, so the blocks give the numbers of one whole block."""


@dataclass
class _PerSample:
    """The results at every pose sample (docs/artefacts.md, simulation.npz)."""

    has: np.ndarray        # (P,) a feed sample with force time steps in its window
    F_mean: np.ndarray
    M_mean: np.ndarray
    defl_w: np.ndarray     # (P, 6) deflection, world axes
    defl_p: np.ndarray     # (P, 6) deflection, workpiece axes
    static_p: np.ndarray   # (P, 6) static part, workpiece axes
    vib: np.ndarray        # (P,) peak-to-peak vibration over a revolution
    mrr: np.ndarray        # (P,) material removal rate, mm^3/s


def _per_sample(job: _Job, prog: _Program, st: _Stats, lp: _Loop,
                modal: _ModalModels | None, o: SimulationOptions,
                whole_C: bool = True) -> _PerSample:
    """Per sample: windows of one revolution around the time the tool passes
    (``whole_C``: C(q) of all samples made and kept in ``job.C``, else per block)."""
    smp, P, K, R_w_p = job.smp, job.P, prog.K, job.R_w_p
    lo, hi = st.lo, st.hi
    has = (hi > lo) & (smp.kind == KIND_FEED)
    lo = np.where(has, lo, 0).astype(np.int64)
    hi = np.where(has, hi, 0).astype(np.int64)
    n = np.maximum(hi - lo, 1)[:, None]
    F_mean = np.where(has[:, None], st.F / n, 0.0)
    M_mean = np.where(has[:, None], st.M / n, 0.0)
    wrench_w = np.hstack([F_mean @ R_w_p.T, M_mean @ R_w_p.T])
    if job.C is not None or whole_C:  # C(q) kept: simulation.npz's compliance_world
        static_w = np.einsum("pij,pj->pi", job.compliance(), wrench_w)
    else:  # C(q) per block only (288 B a sample less held; the same rows)
        static_w = np.empty((P, 6))
        for a in range(0, P, SAMPLE_BLOCK):
            b = min(a + SAMPLE_BLOCK, P)
            static_w[a:b] = np.einsum("pij,pj->pi", job.compliance(np.arange(a, b)),
                                      wrench_w[a:b])
    dyn_excess_w = np.zeros((P, 6))
    if o.dynamics and K:
        mean_u = np.where(has[:, None], st.U / n, 0.0)
        # the modal model in use at the window's centre: that of the last volume step
        # whose first time step is not after it (the models change at lp.model_t)
        at_mid = np.searchsorted(np.asarray(lp.model_t, np.int64),
                                 np.clip((lo + hi) // 2, 0, None), side="right") - 1
        g_mid = np.asarray(lp.model_g, np.int64)[at_mid]
        C_models = np.array(modal.static_C)
        rows = np.flatnonzero(has)
        for a in range(0, len(rows), SAMPLE_BLOCK):  # C of the model (6 x 6) per block only
            r = rows[a:a + SAMPLE_BLOCK]
            dyn_excess_w[r] = mean_u[r] - np.einsum("pij,pj->pi", C_models[g_mid[r]],
                                                    wrench_w[r])
    vib = np.where(has, (st.u_max - st.u_min).max(axis=1, initial=0.0), 0.0) if P else \
        np.zeros(0)
    defl_w = static_w + dyn_excess_w
    defl_p = np.hstack([defl_w[:, :3] @ R_w_p, defl_w[:, 3:] @ R_w_p])
    static_p = np.hstack([static_w[:, :3] @ R_w_p, static_w[:, 3:] @ R_w_p])
    mrr = window_mrr(prog.s_step, prog.removed, prog.dt_s, smp.s_mm) if K else np.zeros(P)
    mrr = np.where(smp.kind == KIND_FEED, mrr, 0.0)
    return _PerSample(has, F_mean, M_mean, defl_w, defl_p, static_p, vib, mrr)


def _arrays(robot: RobotModel, job: _Job, tb: _Program, st: _Stats, ps: _PerSample,
            placement: Placement, keep=None) -> dict:
    """simulation.npz's arrays (docs/artefacts.md): per sample, per revolution and the
    first engagement (never the whole time series: see :mod:`robomill.simulate.series`).
    ``keep``: the names of the arrays to make (None: all)."""
    smp, W, R_w_p = job.smp, job.W, job.R_w_p
    made = {
        "path_s_mm": lambda: smp.s_mm,
        "sample_time_s": lambda: tb.sample_step_t,
        "tcp_ideal_mm": lambda: smp.position_mm,
        "tool_axis": lambda: smp.tool_axis,
        "axes_deg": lambda: np.degrees(robot.axes_from_q(job.q)),
        "force_mean_N": lambda: ps.F_mean,
        "moment_mean_Nmm": lambda: ps.M_mean,
        "force_mean_world_N": lambda: ps.F_mean @ R_w_p.T,
        "deflection_mm": lambda: ps.defl_p[:, :3].copy(),
        "deflection_rot_rad": lambda: ps.defl_p[:, 3:].copy(),
        "deflection_static_mm": lambda: ps.static_p[:, :3].copy(),
        "deflection_world_mm": lambda: ps.defl_w[:, :3].copy(),
        "deflection_rot_world_rad": lambda: ps.defl_w[:, 3:].copy(),
        "tcp_deflected_mm": lambda: smp.position_mm + ps.defl_p[:, :3],
        "vibration_mm": lambda: ps.vib,
        "mrr_mm3_s": lambda: ps.mrr,
        "compliance_world": lambda: job.compliance(),
        "move_index": lambda: smp.move.astype(np.int64),
        "line": lambda: smp.line.astype(np.int64),
        "kind": lambda: smp.kind.astype(np.int8),
        "feed_mm_min": lambda: smp.feed_mm_min,
        "spindle_rpm": lambda: smp.spindle_rpm,
        # the robot model's world is the robot base frame (docs/conventions.md)
        "world_T_workpiece": lambda: W,
    }
    if placement.world_T_base is not None:
        made["cell_world_T_workpiece"] = lambda: np.asarray(placement.world_T_workpiece,
                                                            float)
        made["cell_world_T_base"] = lambda: np.asarray(placement.world_T_base, float)
    if keep is None:
        arrays = {**st.revolution_arrays(), **st.first.arrays()}
        arrays.update((k, f()) for k, f in made.items())
        return arrays
    return {k: made[k]() for k in keep}


SAMPLE_ARRAYS = ("path_s_mm", "sample_time_s", "tcp_ideal_mm", "tool_axis", "axes_deg",
                 "force_mean_N", "moment_mean_Nmm", "force_mean_world_N", "deflection_mm",
                 "deflection_rot_rad", "deflection_static_mm", "deflection_world_mm",
                 "deflection_rot_world_rad", "tcp_deflected_mm", "vibration_mm", "mrr_mm3_s",
                 "compliance_world", "move_index", "line", "kind", "feed_mm_min",
                 "spindle_rpm", "world_T_workpiece")
"""The per-sample arrays of simulation.npz that ``simulate(..., arrays=...)`` can ask for
(the cell frames too when the placement has them)."""


def _summary(robot: RobotModel, job: _Job, tb: _Program, st: _Stats, lp: _Loop,
             ps: _PerSample, n_models: int, placement: Placement,
             o: SimulationOptions) -> tuple[dict, list[str]]:
    """The small figures of simulation.json, the findings (chatter) and the warnings."""
    smp, P, K, T_total, removed = job.smp, job.P, tb.K, tb.T_total, tb.removed
    findings, vib = job.findings, ps.vib
    axes_rad = robot.axes_from_q(job.q)
    st0, tu0 = status_turn(robot, axes_rad[0]) if P else (0, 0)
    cutting = ps.has
    dnorm = np.linalg.norm(ps.defl_p[:, :3], axis=1)
    snorm = np.linalg.norm(ps.static_p[:, :3], axis=1)
    machining_s = float(tb.dt_s[tb.feed].sum()) if K else 0.0
    summary = {
        "removed_volume_mm3": float(removed.sum()),
        "rapid_removed_mm3": float(removed[~tb.feed].sum()) if K else 0.0,
        "tool_rotation_deg": float(placement.tool_rotation_deg),
        "max_deflection_mm": float(dnorm[cutting].max()) if cutting.any() else 0.0,
        "rms_deflection_mm": float(np.sqrt(np.mean(dnorm[cutting] ** 2))) if cutting.any() else 0.0,
        "max_static_deflection_mm": float(snorm[cutting].max()) if cutting.any() else 0.0,
        "max_vibration_mm": float(vib.max()) if P else 0.0,
        "peak_force_N": st.peak_force_N,
        "machining_time_s": machining_s,
        "program_time_s": float(tb.t_end[-1]) if K else 0.0,
        "simulated_time_s": float(tb.n_force @ tb.dtf_k) if K else 0.0,
        "time_steps": T_total,
        "revolutions": st.R,
        "volume_steps": K,
        "samples": P,
        "modal_models": n_models if o.dynamics else 0,
        "damping_ratio": job.zeta if o.dynamics else None,
        "status": int(st0), "turn": int(tu0),
    }
    warnings = list(job.cut.warnings)
    if summary["rapid_removed_mm3"] > 0:
        warnings.append(f"rapid moves remove {summary['rapid_removed_mm3']:.3f} mm^3 of stock")
    idle = tb.feed & ~tb.active if K else np.zeros(0, bool)
    if K and removed[idle].sum() > 0:
        warnings.append(f"feed moves with the spindle off remove {removed[idle].sum():.3f} mm^3 "
                        f"of stock (no forces are computed there; line {lp.idle_line})")
    # self-excited vibration: the TCP vibrates by more than it deflects statically (and by
    # more than UNSTABLE_MIN_MM); with the coupling this is the model's chatter
    unstable = np.flatnonzero(cutting & (vib > np.maximum(snorm, UNSTABLE_MIN_MM))) \
        if o.dynamics else np.zeros(0, np.int64)
    summary["unstable_samples"] = int(len(unstable))
    # chips capped at the cutter's radius (the force kernel's bound): a runaway vibration
    summary["capped_chips"] = int(lp.n_capped[0])
    if summary["capped_chips"]:
        findings.append(Finding(
            "runaway", f"the vibration runs away: {summary['capped_chips']} flute-segment chips "
            f"reached the cutter's radius {job.shape.radius_mm:g} mm and were capped there "
            f"(peak force {summary['peak_force_N']:.0f} N); the cut is unstable beyond what "
            "the model describes", None, severity="warning"))
        warnings.append(findings[-1].message)
    if len(unstable):
        i = int(unstable[0])
        findings.append(Finding(
            "chatter", f"self-excited vibration: the TCP vibrates {vib[i]:.3f} mm peak-to-peak "
            f"(static deflection {snorm[i]:.3f} mm) from path s = {smp.s_mm[i]:.1f} mm on, at "
            f"{len(unstable)} samples; peak force {summary['peak_force_N']:.0f} N",
            int(smp.line[i]), severity="warning"))
        warnings.append(findings[-1].message + f" (line {int(smp.line[i])})")
    summary["findings"] = [f.to_dict() for f in findings]
    return summary, warnings


def simulate(toolpath: Toolpath, placement: Placement, robot: RobotModel, *,
             spindle_rpm: float | None = None, feed_mm_min: float | None = None,
             options: SimulationOptions = SimulationOptions(),
             material: str | CuttingCoefficients | None = None,
             cutters: Cutters | None = None,
             progress: Callable[[float, float], None] | None = None,
             time_series=False, piece_steps: int | None = PIECE_STEPS,
             arrays=None) -> SimulationResult:
    """Simulate the placed program (see the module docstring). ``spindle_rpm`` and
    ``feed_mm_min`` are the design's (None: the program's). ``progress(done_s, total_s)``
    is called with the simulated time after each chunk of volume steps.

    The full time series (every force time step) are not kept: ``time_series=True`` adds
    them to ``arrays`` (held in memory: for short paths and tests), a sink of
    :mod:`robomill.simulate.series` (e.g. ``NpySeriesWriter``) receives them chunk by chunk
    instead.

    ``piece_steps``: volume steps per piece of moves (:func:`move_pieces`; None: the whole
    program in one piece). The results do not depend on it, the memory does.

    ``arrays``: the names of the per-sample arrays of simulation.npz to return (None: all
    of simulation.npz's; e.g. the validation's ``("move_index", "deflection_mm")``): the
    others, the per-revolution statistics and the first engagement are not made, and C(q)
    is made per block and not kept (the same numbers, less memory on a long program).

    Raises :class:`UnsafeJobError` when a pose is unreachable or outside the joint limits.
    """
    o = options
    if arrays is not None:
        cell = {"cell_world_T_workpiece", "cell_world_T_base"}
        if placement.world_T_base is None:
            cell = set()  # the cell frames exist only for a placement in a cell
        unknown = sorted(set(arrays) - set(SAMPLE_ARRAYS) - cell)
        if unknown:
            raise ValueError(f"no per-sample simulation array {unknown}")
    ph = _Phases()
    job = _placed_job(toolpath, placement, robot, spindle_rpm, feed_mm_min, o, material,
                      cutters, ph)
    prog = _program_steps(job, o, piece_steps)
    ph.lap("setup")
    modal = None
    if o.dynamics:
        at = _model_samples(job, o)
        modal = _ModalModels(robot, job.q, at, job.zeta, prog.dts)
    ph.lap("modal")
    sink = _series_sink(time_series)
    try:
        st, lp = _cut_along(robot, job, prog, o, progress, ph, sink, modal,
                            revolutions=arrays is None)
    except BaseException:
        if sink is not None:
            sink.abort()
        raise
    whole_C = arrays is None or "compliance_world" in arrays
    ps = _per_sample(job, prog, st, lp, modal, o, whole_C)
    summary, warnings = _summary(robot, job, prog, st, lp, ps,
                                 len(modal.at) if modal is not None else 0, placement, o)
    # what only the per-sample results and the summary needed goes before the artefact's
    # arrays are made (the largest moment of a long job)
    st.release_samples()
    prog.release_steps()
    modal = lp = None
    out = _arrays(robot, job, prog, st, ps, placement, arrays)
    if time_series is True:
        out.update(sink.arrays())
    ph.lap("post")
    return SimulationResult(out, summary, job.grid, job.findings, tuple(warnings),
                            ph.wall, ph.cpu)


def read_simulation(path, *, expected_inputs=None, force: bool = False):
    """simulation.npz as an :class:`robomill.artefacts.Artefact`, refused (ArtefactError,
    exit 2) when it is of an older schema than :data:`SIMULATION_VERSION` (a stale artefact:
    version 1 holds the full time series and none of the statistics) or, unless ``force``,
    newer or made from other inputs."""
    from robomill.artefacts import read_npz
    from robomill.errors import ArtefactError

    art = read_npz(path, "simulation", SIMULATION_VERSION, expected_inputs=expected_inputs,
                   force=force)
    if art.version < SIMULATION_VERSION:
        raise ArtefactError(
            f"stale artefact: schema robomill.simulation version {art.version} (the full time "
            f"series) predates version {SIMULATION_VERSION} (per-revolution statistics); "
            "re-run robomill simulate", file=str(path))
    return art
