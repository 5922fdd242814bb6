"""Workpiece placement: where in the cell, at which rotation about Z0 and with which free
rotation of the spindle about the tool axis the robot deflects least under the job's
process forces (the paper's section 6, docs/placement.md).

Variables ``v = [x, y, z, gamma, spin]``: the world position of the stock's bounding-box
centre (x, y) and bottom (z), mm; the rotation gamma of the workpiece about Z0, rad; the
spindle's rotation ``spin`` about the tool axis (``robomill.robot.ik.tool_pose``'s free angle), rad,
one value for the whole job (a smooth function along the path is left for later). The
placement is ``world_T_workpiece = Trans(x, y, z) RotZ(gamma) Trans(-c)`` with c the
stock's bounding-box bottom centre in the workpiece frame.

Objective: the mean translational TCP deflection ``|dp| = |(C(q) w)[:3]|`` over the cutting
poses of the path sampled every ``step_mm`` (10 mm), with precomputed static wrenches (the
load on the tool, workpiece axes, N and N*mm; rotated with the workpiece).

Constraints (each graded, so the annealing is drawn towards feasibility): every pose
reachable with one KUKA status for the whole job; joint limits with a margin; wrist, elbow
and shoulder singularity margins; continuous axes (a bounded change between neighbouring
samples); no collision of the robot's capsules (cell envelope, holder, tool) with the stock
(oriented boxes after the placement), the table and the obstacles; the stock inside the
workspace box and clear of the table and the obstacles. A final check at fine resolution
(samples at most 1 mm apart on every move) confirms the chosen placement.

Pure library: no printing; the CLI (``cli/place.py``) reads, calls :func:`place`, writes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from robomill.cell import Cell
from robomill.errors import Finding, InputError, UnsafeJobError
from robomill.robot import RobotModel, _geometry, elbow_phi_rad
from robomill.sampling import PathSamples, sample_path
from robomill.toolpath import KIND_FEED, KIND_RAPID, StockBox, Toolpath

from . import _kernels as _k
from .anneal import AnnealResult, anneal, compass

SCHEMA_KIND = "placement"
SCHEMA_VERSION = 1

# box groups
_BOX_STOCK, _BOX_TABLE, _BOX_OBSTACLE = 0, 1, 2
# capsule groups: robot and spindle (cell clearance to everything); tool shank (tool
# clearance to everything); the cutting part (tool clearance to the table and obstacles)
_CAP_ROBOT, _CAP_SHANK, _CAP_FLUTES = 0, 1, 2

_CODE_NAMES = (
    (_k.CODE_UNREACHABLE, "reach", "out of reach"),
    (_k.CODE_LIMIT, "joint_limit", "joint-limit margin"),
    (_k.CODE_WRIST, "wrist_singularity", "wrist singularity margin (|A5|)"),
    (_k.CODE_ELBOW, "elbow_singularity", "elbow singularity margin"),
    (_k.CODE_SHOULDER, "shoulder_singularity", "shoulder singularity margin"),
    (_k.CODE_COLLISION, "collision", "collision clearance"),
    (_k.CODE_JUMP, "continuity", "axis continuity"),
)


@dataclass(frozen=True)
class PlacementOptions:
    """Everything that tunes the placement (all recorded in placement.json)."""

    step_mm: float = 10.0                 # sampling of the optimisation
    fine_step_mm: float = 1.0             # sampling of the final check
    limit_margin_deg: float = 5.0         # to every joint limit
    wrist_margin_deg: float = 10.0        # |A5| away from 0 (A4 || A6)
    elbow_margin_deg: float = 10.0        # A3 away from the stretched/folded arm
    shoulder_margin_mm: float = 300.0     # wrist centre away from the A1 axis
    max_axis_step_deg: float = 5.0        # axis change allowed between neighbours, plus:
    max_axis_rate_deg_per_mm: float = 3.0     # ... per mm of path between them
    max_axis_rate_per_tool_rotation: float = 3.0  # ... per degree the tool axis turns
    band_deg: float = 1.0                 # added to the angle margins while optimising
    band_mm: float = 5.0                  # added to clearances and the shoulder margin
    fine_rounds: int = 3                  # re-polish rounds with the failed fine poses
    statuses: tuple[int, ...] = (2, 6)    # KUKA statuses tried (basic area, elbow up)
    optimise_tool_rotation: bool = True
    starts: int = 8
    iterations: int = 1200               # annealing evaluations per start
    polish: int = 300                    # compass-search evaluations per start (at most)
    seed: int = 0

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class ToolGeometry:
    """The cutter as the collision check sees it."""

    radius_mm: float
    flute_length_mm: float
    tool_length_mm: float  # TCP distance from the spindle nose (the robot's tool length)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def ik_geometry_array(robot: RobotModel) -> np.ndarray:
    """The packed IK geometry of the kernels (see ``robomill/place/_kernels.py``)."""
    g = _geometry(robot)
    geo = np.zeros(28)
    geo[0] = g.z1
    geo[1:7] = g.s
    geo[7:16] = np.asarray(g.R12).reshape(9)
    geo[16:19] = g.t12
    geo[19:21] = g.l2
    geo[21:23] = g.w4
    geo[23] = g.wrist_sign
    geo[24] = g.d8
    geo[25] = g.theta3_stretched
    geo[26] = robot.description.frames[5].alpha_rad
    geo[27] = elbow_phi_rad(robot)
    return geo


def robot_kernel_args(robot: RobotModel) -> dict[str, np.ndarray]:
    k = robot.description.kernel_arrays()
    d = robot.description
    return {"geo": ik_geometry_array(robot), "alpha": k["alpha"], "xyz": k["xyz"],
            "qidx": k["qidx"], "qsign": k["qsign"],
            "tcp": np.ascontiguousarray(robot.tcp_offset_mm, dtype=np.float64),
            "stiffness": np.ascontiguousarray(robot.stiffness_Nmm_per_rad, dtype=np.float64),
            "ax_sign": d.q_sign.astype(np.float64), "ax_off": d.q_offset_rad.astype(np.float64),
            "lo": robot.axes_min_rad.astype(np.float64),
            "hi": robot.axes_max_rad.astype(np.float64)}


def ik_batch(robot: RobotModel, world_T_tool: np.ndarray, status: int, *,
             continuous: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fast analytic IK of many TCP poses (n, 4, 4) for one KUKA status: KUKA axes (n, 6) rad
    (NaN where unreachable) and a reachability mask. Limits are not applied: the axes are
    the copies continuous along the sequence (``continuous``) or, per pose, those farthest
    inside the limits."""
    T = np.ascontiguousarray(world_T_tool, dtype=np.float64).reshape(-1, 4, 4)
    a = robot_kernel_args(robot)
    axes = np.empty((len(T), 6))
    ok = np.empty(len(T), dtype=np.bool_)
    _k.ik_batch(T, int(status), a["geo"], a["alpha"], a["xyz"], a["qidx"], a["qsign"],
                a["tcp"], a["ax_sign"], a["ax_off"], a["lo"], a["hi"], bool(continuous),
                axes, ok)
    return axes, ok


def frame_origins_batch(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n, 9, 3, 3) and origins (n, 9, 3) of the frames 1..8 and the TCP at
    model angles q (n, 6) (the batch twin of ``RobotModel.frame_poses``)."""
    q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 6)
    a = robot_kernel_args(robot)
    R = np.empty((len(q), 9, 3, 3))
    p = np.empty((len(q), 9, 3))
    _k.frame_origins_batch(q, a["alpha"], a["xyz"], a["qidx"], a["qsign"], a["tcp"], R, p)
    return R, p


def envelope_capsules(robot: RobotModel, cell: Cell, tool: ToolGeometry) -> list[tuple]:
    """The capsules of the robot's envelope (the cell's [[envelope.capsule]]) and of the tool
    as (name, frame0, point0, frame1, point1, radius, group): holder, shank and flutes on
    the tool axis (x of the flange frame, at the TCP's y, z offset), from the spindle nose
    (x = 0) to the tip (x = tool length). Frames: 0 the robot base, 1..8 Table 1's."""
    out = []
    for c in cell.envelope:
        out.append((c.name, c.frame0, c.point0_mm, c.frame1, c.point1_mm, c.radius_mm,
                    _CAP_ROBOT))
    ty, tz = float(robot.tcp_offset_mm[1]), float(robot.tcp_offset_mm[2])
    h = cell.holder
    L = tool.tool_length_mm
    r = tool.radius_mm
    x_holder_end = max(0.0, L - h.stickout_mm)
    x_flute = max(x_holder_end, L - tool.flute_length_mm)
    if x_holder_end > h.radius_mm:
        out.append(("tool holder", 8, (0.0, ty, tz), 8,
                    (x_holder_end - h.radius_mm, ty, tz), h.radius_mm, _CAP_ROBOT))
    if x_flute > x_holder_end:
        out.append(("tool shank", 8, (x_holder_end, ty, tz), 8, (x_flute, ty, tz), r,
                    _CAP_SHANK))
    out.append(("tool flutes", 8, (x_flute, ty, tz), 8, (max(x_flute, L - r), ty, tz),
                r, _CAP_FLUTES))
    return out


_CLEAR_BLOCK = 16384  # poses per block of _capsule_clearances


def _capsule_clearances(robot: RobotModel, caps: list[tuple], axes_rad: np.ndarray,
                        base_T_world: np.ndarray, centres_world: np.ndarray,
                        R_world: np.ndarray, half_mm: np.ndarray) -> np.ndarray:
    """Clearance (mm, (n, capsules, boxes); <= 0: touching or inside) of every capsule at
    every pose (KUKA axes, rad, (n, 6)) to oriented boxes given in the world frame; in
    blocks of poses (the frames of a long path, ~1 kB a pose, are never held at once; the
    same numbers pose by pose)."""
    a = np.asarray(axes_rad, dtype=np.float64).reshape(-1, 6)
    if len(a) > _CLEAR_BLOCK:
        return np.concatenate([
            _capsule_clearances(robot, caps, a[b0:b0 + _CLEAR_BLOCK], base_T_world,
                                centres_world, R_world, half_mm)
            for b0 in range(0, len(a), _CLEAR_BLOCK)], axis=0)
    from robomill.cell import clearance
    bR = base_T_world[:3, :3]
    bc = centres_world @ bR.T + base_T_world[:3, 3]
    bRs = np.einsum("ij,bjk->bik", bR, R_world)
    q = robot.q_from_axes(a)
    R, p = frame_origins_batch(robot, q)
    n, K = len(q), len(caps)
    seg = np.empty((n, K, 2, 3))
    for k, c in enumerate(caps):
        for e, (f, local) in enumerate(((c[1], c[2]), (c[3], c[4]))):
            v = np.asarray(local, dtype=np.float64)
            seg[:, k, e] = v if f == 0 else p[:, f - 1] + R[:, f - 1] @ v
    radius = np.tile(np.array([c[5] for c in caps]), n)
    return clearance(seg[:, :, 0].reshape(-1, 3), seg[:, :, 1].reshape(-1, 3), radius,
                     np.ascontiguousarray(bc), np.ascontiguousarray(bRs),
                     np.asarray(half_mm, dtype=np.float64)).reshape(n, K, len(half_mm))


def _cell_boxes(cell: Cell) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Names, world centres, rotations and half sizes of the cell's table and obstacles."""
    boxes = [cell.table] + list(cell.obstacles)
    names = [f"table ({cell.table.name})"] + [o.name for o in cell.obstacles]
    return (names, np.array([b.center_mm for b in boxes], dtype=np.float64),
            np.array([np.eye(3) for _ in boxes]),
            np.array([b.half_mm for b in boxes], dtype=np.float64))


def _clearance_findings(caps, need, clr, names, where: str, line) -> list[Finding]:
    short = clr < need[None, :, None] - 1e-9
    worst: dict[tuple[int, int], list] = {}
    for k, j in zip(*np.nonzero(short.any(axis=0))):
        hit = np.flatnonzero(short[:, k, j])
        worst[(int(k), int(j))] = [len(hit), float(clr[hit, k, j].min()), hit[0]]
    out = []
    n = clr.shape[0]
    for (k, j), (n_hit, c, first) in sorted(worst.items()):
        touch = "touches or enters" if c <= 0.0 else f"is {c:.2f} mm from"
        needed = float(need[k])
        out.append(Finding("collision", f"{caps[k][0]} {touch} {names[j]} (needs {needed:g} "
                           f"mm clearance) {where(n_hit, n, first)}", line(first)))
    return out


def cell_collisions(robot: RobotModel, cell: Cell, axes_rad: np.ndarray,
                    line: np.ndarray) -> list[Finding]:
    """The poses (KUKA axes, rad, (n, 6)) at which the robot's envelope or the tool comes
    closer to the cell's table or obstacles than the cell's clearances (the robot's, the
    tool's): one error finding per capsule and box, with the count and the first APT line.
    The stock is not checked (its geometry is the job's, not the cell's). The tool is its
    axis, radius 0, from the holder to the tip: never stricter than ``place``'s check with
    the real cutter, so a job that ``place`` accepted passes, and one whose tool or arm runs
    into the table (an edited placement) does not."""
    if cell.holder is None:
        raise InputError("the cell has no [tool_holder] table (holder radius, tool "
                         "stick-out, tool clearance)", file=cell.source)
    L = robot.tool_length_mm
    caps = envelope_capsules(robot, cell, ToolGeometry(0.0, L, L))
    need = np.array([cell.clearance_mm if c[6] == _CAP_ROBOT else cell.holder.tool_clearance_mm
                     for c in caps])
    names, bc, bR, bh = _cell_boxes(cell)
    base_T_world = np.linalg.inv(np.asarray(cell.world_T_base, dtype=np.float64))
    clr = _capsule_clearances(robot, caps, axes_rad, base_T_world, bc, bR, bh)
    line = np.asarray(line)
    return _clearance_findings(caps, need, clr, names,
                               lambda n_hit, n, first: f"at {n_hit} of {n} poses written",
                               lambda first: int(line[first]))


PTP_STEP_DEG = 0.1
"""Largest axis step between the samples of a PTP motion's collision check: at the KR 240
R2500's 2.9 m reach a point moves at most 5 mm between two samples."""


def ptp_axes(a_rad: np.ndarray, b_rad: np.ndarray, step_deg: float = PTP_STEP_DEG
             ) -> np.ndarray:
    """Axis angles (rad, (n, 6)) along a PTP motion from ``a`` to ``b``: a synchronised PTP
    starts and stops every axis together on one velocity profile, so the axes move on the
    straight line between the two in axis space; sampled so that no axis moves more than
    ``step_deg`` between two samples, both ends included."""
    a = np.asarray(a_rad, dtype=np.float64).reshape(6)
    b = np.asarray(b_rad, dtype=np.float64).reshape(6)
    n = max(2, int(math.ceil(np.degrees(np.abs(b - a).max()) / step_deg)) + 1)
    t = np.linspace(0.0, 1.0, n)
    return a[None] + t[:, None] * (b - a)[None]


def ptp_collisions(robot: RobotModel, cell: Cell, name: str, a_rad: np.ndarray,
                   b_rad: np.ndarray, *, tool: ToolGeometry | None = None,
                   stock_world: tuple | None = None, line: int | None = None
                   ) -> list[Finding]:
    """Collisions on a PTP motion (``name``: "from HOME to the start pose", say) between
    two sets of axes (rad): the robot's envelope and the tool (``tool``: the job's cutter;
    without it the tool's axis, radius 0) against the cell's table and obstacles with the
    cell's clearances, and against the stock (``stock_world``: names, world centres,
    rotations, half sizes of its boxes) where given: there the arm and the holder need the
    cell's clearance, the shank and the flutes must not touch (a PTP that ends on the stock's
    surface is allowed). One error finding per capsule and box, with the first axes that
    collide."""
    if cell.holder is None:
        raise InputError("the cell has no [tool_holder] table (holder radius, tool "
                         "stick-out, tool clearance)", file=cell.source)
    L = robot.tool_length_mm
    caps = envelope_capsules(robot, cell, tool or ToolGeometry(0.0, L, L))
    axes = ptp_axes(a_rad, b_rad)
    names, bc, bR, bh = _cell_boxes(cell)
    base_T_world = np.linalg.inv(np.asarray(cell.world_T_base, dtype=np.float64))
    n_cell = len(names)
    need_cell = [cell.clearance_mm if c[6] == _CAP_ROBOT else cell.holder.tool_clearance_mm
                 for c in caps]
    if stock_world is not None:
        s_names, s_c, s_R, s_h = stock_world
        names = names + list(s_names)
        bc, bR, bh = np.vstack([bc, s_c]), np.concatenate([bR, s_R]), np.vstack([bh, s_h])
    clr = _capsule_clearances(robot, caps, axes, base_T_world, bc, bR, bh)
    findings = _clearance_findings(
        caps, np.array(need_cell), clr[:, :, :n_cell], names[:n_cell],
        lambda n_hit, n, first: _ptp_where(name, axes[first]), lambda first: line)
    if stock_world is not None:
        need_stock = np.array([cell.clearance_mm if c[6] == _CAP_ROBOT else 0.0
                               for c in caps])
        findings += _clearance_findings(
            caps, need_stock, clr[:, :, n_cell:], names[n_cell:],
            lambda n_hit, n, first: _ptp_where(name, axes[first]), lambda first: line)
    return findings


def _ptp_where(name: str, axes_rad: np.ndarray) -> str:
    a = ", ".join(f"A{i + 1} {v:.1f}" for i, v in enumerate(np.degrees(axes_rad)))
    return f"on the PTP {name} (first at {a} deg)"


def box_penetration_mm(c_a: np.ndarray, R_a: np.ndarray, h_a: np.ndarray,
                       c_b: np.ndarray, R_b: np.ndarray, h_b: np.ndarray) -> float:
    """How deep two oriented boxes (centres, rotations, half sizes; one frame) overlap: the
    smallest overlap of their projections over the 15 separating axes (faces of each, cross
    products of edges). <= 0: apart or touching (the separation, on the best axis)."""
    axes = [R_a[:, i] for i in range(3)] + [R_b[:, i] for i in range(3)]
    axes += [np.cross(R_a[:, i], R_b[:, j]) for i in range(3) for j in range(3)]
    d = np.asarray(c_b, dtype=np.float64) - np.asarray(c_a, dtype=np.float64)
    best = math.inf
    for L in axes:
        n = float(np.linalg.norm(L))
        if n < 1e-9:  # parallel edges: covered by the face axes
            continue
        L = L / n
        ra = float(np.abs(R_a.T @ L) @ h_a)
        rb = float(np.abs(R_b.T @ L) @ h_b)
        best = min(best, ra + rb - abs(float(L @ d)))
    return best


def stock_world_boxes(stock: tuple[StockBox, ...], world_T_workpiece: np.ndarray
                      ) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """The stock's boxes in the world (names, centres, rotations, half sizes)."""
    W = np.asarray(world_T_workpiece, dtype=np.float64)
    lo = np.array([b.min_mm for b in stock], dtype=np.float64)
    hi = np.array([b.max_mm for b in stock], dtype=np.float64)
    c = 0.5 * (lo + hi) @ W[:3, :3].T + W[:3, 3]
    return ([f"stock box {i + 1}" for i in range(len(stock))], c,
            np.array([W[:3, :3] for _ in stock]), 0.5 * (hi - lo))


def stock_cell_findings(cell: Cell, stock: tuple[StockBox, ...],
                        world_T_workpiece: np.ndarray) -> list[Finding]:
    """The stock where a placement puts it, checked against the cell (emit-krl does not
    trust the placement): its boxes' corners inside the workspace box, and no box overlapping
    the table or an obstacle by more than 0.01 mm (any rotation: separating axes)."""
    names, c, R, h = stock_world_boxes(stock, world_T_workpiece)
    out = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = np.concatenate([c[i] + (signs * h[i]) @ R[i].T for i in range(len(c))])
    ws_lo = np.asarray(cell.workspace.min_mm, dtype=np.float64)
    ws_hi = np.asarray(cell.workspace.max_mm, dtype=np.float64)
    excess = float(np.max(np.maximum(ws_lo - corners, corners - ws_hi)))
    if excess > 1e-6:
        out.append(Finding("workspace", f"the stock leaves the cell's workspace box "
                           f"{list(cell.workspace.min_mm)} .. {list(cell.workspace.max_mm)} mm "
                           f"by {excess:.1f} mm"))
    f_names, f_c, f_R, f_h = _cell_boxes(cell)
    for i in range(len(c)):
        for j in range(len(f_c)):
            depth = box_penetration_mm(c[i], R[i], h[i], f_c[j], f_R[j], f_h[j])
            if depth > 0.01:
                out.append(Finding("collision", f"{names[i]} overlaps {f_names[j]} by "
                                   f"{depth:.1f} mm"))
    return out


def rot_z(g: float) -> np.ndarray:
    c, s = math.cos(g), math.sin(g)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def stock_boxes(tp: Toolpath) -> tuple[StockBox, ...]:
    """The job's stock boxes; placement needs them (the workpiece's extent). An STL stock
    is its mesh's bounding box (docs/placement.md): the collision and workspace checks are
    then conservative (the box holds the mesh); the forces machine the mesh's voxels."""
    if tp.stock is not None and not tp.stock.boxes and len(tp.stock.solids) == 1:
        from pathlib import Path

        from robomill.stock import stl_bounding_box

        stl = tp.stock.solids[0]
        p = Path(stl.path)
        if not p.is_absolute() and tp.source:
            p = Path(tp.source).parent / p
        lo, hi = stl_bounding_box(p)
        return (StockBox(tuple(float(x) for x in lo), tuple(float(x) for x in hi),
                         stl.line),)
    if tp.stock is None or not tp.stock.boxes:
        raise InputError("placement needs the stock: annotate the program with "
                         "'$$ robomill stock box xmin,ymin,zmin,xmax,ymax,zmax' or "
                         "'$$ robomill stock stl FILE'", file=tp.source)
    return tp.stock.boxes


def tool_geometry(tp: Toolpath, robot: RobotModel) -> ToolGeometry:
    """The largest cutter of the job (diameter, flute length) at the robot's tool length."""
    if not tp.tools:
        raise InputError("placement needs the cutter: the program has no CUTTER record",
                         file=tp.source)
    t = max(tp.tools, key=lambda t: t.diameter_mm)
    flute = max((x.flute_length_mm or 0.0) for x in tp.tools)
    if not flute > 0:
        flute = 2.0 * t.diameter_mm  # CUTTER without a flute length: 2 diameters, documented
    return ToolGeometry(0.5 * t.diameter_mm, min(flute, robot.tool_length_mm),
                        robot.tool_length_mm)


# ----------------------------------------------------------------------------------------
# the problem
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoseSet:
    """Poses of a path (workpiece frame) with their wrenches and bookkeeping."""

    position_mm: np.ndarray   # (n, 3)
    tool_axis: np.ndarray     # (n, 3)
    wrench_wp: np.ndarray     # (n, 6) N, N*mm, workpiece axes, load on the tool
    cut: np.ndarray           # (n,) int64, 1 where the deflection counts (feed moves)
    max_step_rad: np.ndarray  # (n,) allowed axis change from the previous pose
    line: np.ndarray          # (n,) APT line of the move
    move: np.ndarray          # (n,) toolpath point ending the move
    s_mm: np.ndarray | None = None  # (n,) path length (orders merged pose sets)

    def __len__(self) -> int:
        return len(self.position_mm)


def _max_steps(position_mm: np.ndarray, tool_axis: np.ndarray,
               options: PlacementOptions) -> np.ndarray:
    """Largest axis change allowed from the previous pose (rad): a floor, plus a rate per
    mm of path and per radian that the tool axis turns between the two poses."""
    n = len(position_mm)
    ds = np.zeros(n)
    dth = np.zeros(n)
    if n > 1:
        ds[1:] = np.linalg.norm(np.diff(position_mm, axis=0), axis=1)
        c = np.clip(np.sum(tool_axis[1:] * tool_axis[:-1], axis=1), -1, 1)
        dth[1:] = np.arccos(c)
    return np.ascontiguousarray(math.radians(options.max_axis_step_deg)
                                + math.radians(options.max_axis_rate_deg_per_mm) * ds
                                + options.max_axis_rate_per_tool_rotation * dth)


def merge_poses(a: PoseSet, b: PoseSet, options: PlacementOptions) -> PoseSet:
    """The poses of a and b in path order (a's first where equal), steps recomputed."""
    if a.s_mm is None or b.s_mm is None:
        raise ValueError("merging needs the path length of the poses")
    s = np.r_[a.s_mm, b.s_mm]
    order = np.lexsort((np.r_[np.zeros(len(a)), np.ones(len(b))], s))
    cat = lambda x, y: np.ascontiguousarray(np.concatenate([x, y])[order])  # noqa: E731
    pos, ax = cat(a.position_mm, b.position_mm), cat(a.tool_axis, b.tool_axis)
    return PoseSet(pos, ax, cat(a.wrench_wp, b.wrench_wp), cat(a.cut, b.cut),
                   _max_steps(pos, ax, options), cat(a.line, b.line), cat(a.move, b.move),
                   cat(a.s_mm, b.s_mm))


def subset_poses(a: PoseSet, idx: np.ndarray, *, cut: bool = False) -> PoseSet:
    """Some poses of a (their wrenches kept, ``cut`` 0 unless asked: constraint-only)."""
    idx = np.asarray(idx, dtype=np.int64)
    c = a.cut[idx] if cut else np.zeros(len(idx), np.int64)
    return PoseSet(a.position_mm[idx], a.tool_axis[idx], a.wrench_wp[idx], c,
                   a.max_step_rad[idx], a.line[idx], a.move[idx],
                   None if a.s_mm is None else a.s_mm[idx])


def pose_set(samples: PathSamples, wrench_wp: np.ndarray | None,
             options: PlacementOptions) -> PoseSet:
    n = len(samples)
    w = np.zeros((n, 6)) if wrench_wp is None else np.asarray(wrench_wp, dtype=np.float64)
    if w.shape != (n, 6):
        raise ValueError(f"wrenches must have shape ({n}, 6) (one per sample), not {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("wrenches contain NaN or infinity")
    step = _max_steps(samples.position_mm, samples.tool_axis, options)
    cut = (samples.kind == KIND_FEED).astype(np.int64)
    return PoseSet(np.ascontiguousarray(samples.position_mm, dtype=np.float64),
                   np.ascontiguousarray(samples.tool_axis, dtype=np.float64),
                   np.ascontiguousarray(w), cut, np.ascontiguousarray(step),
                   np.asarray(samples.line, dtype=np.int64),
                   np.asarray(samples.move, dtype=np.int64),
                   np.asarray(samples.s_mm, dtype=np.float64))


@dataclass(frozen=True)
class PoseEvaluation:
    """Per-pose results of one placement (``_place_kernels.evaluate_poses``)."""

    status: int
    axes_rad: np.ndarray
    code: np.ndarray
    violation: np.ndarray
    deflection_mm: np.ndarray
    clearance_mm: np.ndarray   # smallest clearance minus the required one
    clearance_capsule: np.ndarray
    clearance_box: np.ndarray
    limit_margin_rad: np.ndarray
    wrist_rad: np.ndarray
    elbow_rad: np.ndarray
    shoulder_mm: np.ndarray


@dataclass(frozen=True)
class Evaluation:
    """One placement on one pose set: objective, graded violation and the details."""

    v: np.ndarray
    status: int
    objective_mm: float        # mean |dp| over the cutting poses (inf if not computable)
    max_deflection_mm: float
    violation: float
    workspace_excess_mm: float
    stock_overlap_mm: float
    poses: PoseEvaluation

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


class PlacementProblem:
    """A job in a cell for a robot: builds the arrays once and evaluates placements.

    Not mutated by an evaluation (every call allocates its own outputs)."""

    def __init__(self, robot: RobotModel, cell: Cell, stock: tuple[StockBox, ...],
                 tool: ToolGeometry, poses: PoseSet, options: PlacementOptions,
                 fine_poses: PoseSet | None = None) -> None:
        if not options.statuses:
            raise ValueError("at least one KUKA status must be tried")
        if cell.holder is None:
            raise InputError("the cell has no [tool_holder] table (holder radius, tool "
                             "stick-out, tool clearance)", file=cell.source)
        self.robot = robot
        self.cell = cell
        self.stock = tuple(stock)
        self.tool = tool
        self.poses = poses
        self.fine_poses = fine_poses
        self.options = options
        self._a = robot_kernel_args(robot)
        lo = np.array([b.min_mm for b in self.stock])
        hi = np.array([b.max_mm for b in self.stock])
        self.stock_min_mm = lo.min(axis=0)
        self.stock_max_mm = hi.max(axis=0)
        c = 0.5 * (self.stock_min_mm + self.stock_max_mm)
        self.stock_anchor_mm = np.array([c[0], c[1], self.stock_min_mm[2]])
        self._stock_c_wp = 0.5 * (lo + hi)
        self._stock_h = np.ascontiguousarray(0.5 * (hi - lo))
        # base frame
        self.world_T_base = np.asarray(cell.world_T_base, dtype=np.float64)
        self.base_T_world = np.linalg.inv(self.world_T_base)
        bR = self.base_T_world[:3, :3]
        self._ref = np.ascontiguousarray(np.array([bR @ [1.0, 0, 0], bR @ [0, 0, 1.0],
                                                   bR @ [0, 1.0, 0]]))
        # fixed boxes (table, obstacles) in the base frame
        fixed = [cell.table] + list(cell.obstacles)
        self._fixed_boxes = fixed
        self._fixed_c = np.array([self._to_base(b.center_mm) for b in fixed])
        self._fixed_R = np.array([bR for _ in fixed])
        self._fixed_h = np.ascontiguousarray(np.array([b.half_mm for b in fixed]))
        self._fixed_c_world = np.ascontiguousarray(np.array([b.center_mm for b in fixed]))
        self._all_h = np.ascontiguousarray(np.vstack([self._stock_h, self._fixed_h]))
        self._stock_R_shape = (len(self.stock), 3, 3)
        lo_, hi_ = self.stock_min_mm, self.stock_max_mm
        self._corners_wp = np.array([[x, y, z] for x in (lo_[0], hi_[0])
                                     for y in (lo_[1], hi_[1]) for z in (lo_[2], hi_[2])])
        self._ws_min = np.asarray(cell.workspace.min_mm, dtype=np.float64)
        self._ws_max = np.asarray(cell.workspace.max_mm, dtype=np.float64)
        self._box_group = np.ascontiguousarray(np.array(
            [_BOX_STOCK] * len(self.stock) + [_BOX_TABLE]
            + [_BOX_OBSTACLE] * len(cell.obstacles), dtype=np.int64))
        self.box_names = ([f"stock box {i + 1}" for i in range(len(self.stock))]
                          + [f"table ({cell.table.name})"] + [o.name for o in cell.obstacles])
        # capsules
        self.capsules = self._capsules()
        self._cap_frame = np.ascontiguousarray(
            np.array([[c[1], c[3]] for c in self.capsules], dtype=np.int64))
        self._cap_local = np.ascontiguousarray(
            np.array([[c[2], c[4]] for c in self.capsules], dtype=np.float64))
        self._cap_radius = np.ascontiguousarray(np.array([c[5] for c in self.capsules]))
        self._cap_group = np.ascontiguousarray(np.array([c[6] for c in self.capsules],
                                                        dtype=np.int64))
        self.capsule_names = [c[0] for c in self.capsules]
        h = cell.holder
        self._group_clearance = np.array([cell.clearance_mm, h.tool_clearance_mm,
                                          h.tool_clearance_mm])
        self._group_mask = np.array([[1, 1, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)
        # bounds of the variables
        ws = cell.workspace
        height = self.stock_max_mm[2] - self.stock_min_mm[2]
        zlo = ws.min_mm[2]
        zhi = max(zlo, ws.max_mm[2] - height)
        tau = math.pi
        self.lo = np.array([ws.min_mm[0], ws.min_mm[1], zlo, -tau, -tau])
        self.hi = np.array([ws.max_mm[0], ws.max_mm[1], zhi, tau, tau])
        if not options.optimise_tool_rotation:
            self.lo[4] = self.hi[4] = 0.0
        self.periodic = np.array([False, False, False, True, options.optimise_tool_rotation])
        # the constant arguments of the kernel (evaluate_placement's order)
        a = self._a
        self._kernel_robot = (a["geo"], a["alpha"], a["xyz"], a["qidx"], a["qsign"], a["tcp"],
                              a["stiffness"], a["ax_sign"], a["ax_off"], a["lo"], a["hi"])
        self._kernel_capsules = (self._cap_frame, self._cap_local, self._cap_radius,
                                 self._cap_group, self._box_group)
        o = options
        # the optimisation's poses are some mm apart: they keep a band beyond the required
        # margins so that the poses between them (the fine check's) keep the margins too;
        # [exact] -> (limit, wrist, elbow, shoulder margins, group clearances)
        self._kernel_margins = {
            exact: (math.radians(o.limit_margin_deg + bd), math.radians(o.wrist_margin_deg + bd),
                    math.radians(o.elbow_margin_deg + bd), float(o.shoulder_margin_mm + bm),
                    self._group_clearance + bm)
            for exact, bd, bm in ((False, o.band_deg, o.band_mm), (True, 0.0, 0.0))}

    # geometry ---------------------------------------------------------------------------
    def _to_base(self, p_world: np.ndarray) -> np.ndarray:
        return self.base_T_world[:3, :3] @ np.asarray(p_world) + self.base_T_world[:3, 3]

    def _capsules(self) -> list[tuple]:
        return envelope_capsules(self.robot, self.cell, self.tool)

    def world_T_workpiece(self, v: np.ndarray) -> np.ndarray:
        """The placement of a variable vector [x, y, z, gamma, spin]."""
        c, s = math.cos(float(v[3])), math.sin(float(v[3]))
        ax, ay, az = self.stock_anchor_mm
        return np.array([[c, -s, 0.0, float(v[0]) - (c * ax - s * ay)],
                         [s, c, 0.0, float(v[1]) - (s * ax + c * ay)],
                         [0.0, 0.0, 1.0, float(v[2]) - az],
                         [0.0, 0.0, 0.0, 1.0]])

    def v_from_default(self) -> np.ndarray:
        d = self.cell.default_placement
        if d is None:
            ws = self.cell.workspace
            return np.array([0.5 * (ws.min_mm[0] + ws.max_mm[0]),
                             0.5 * (ws.min_mm[1] + ws.max_mm[1]), ws.min_mm[2], 0.0, 0.0])
        return np.array([d.stock_center_x_mm, d.stock_center_y_mm, d.stock_bottom_z_mm,
                         math.radians(d.gamma_deg), math.radians(d.tool_rotation_deg)])

    def stock_corners_world(self, v: np.ndarray, T: np.ndarray | None = None) -> np.ndarray:
        T = self.world_T_workpiece(v) if T is None else T
        return self._corners_wp @ T[:3, :3].T + T[:3, 3]

    def workspace_excess_mm(self, v: np.ndarray, T: np.ndarray | None = None) -> float:
        """Sum over the stock bounding box's corners of how far each lies outside the
        workspace box, mm (0 inside)."""
        c = self.stock_corners_world(v, T)
        return float(np.sum(np.maximum(self._ws_min - c, 0.0))
                     + np.sum(np.maximum(c - self._ws_max, 0.0)))

    def stock_overlap_mm(self, v: np.ndarray, T: np.ndarray | None = None
                         ) -> tuple[float, int]:
        """Largest penetration depth (mm) of a stock box into the table or an obstacle
        (separating axes in the world's x-y plane and along Z0; the stock turns about Z0
        and the cell's boxes are axis-aligned), and that fixed box's index (-1 if none)."""
        T = self.world_T_workpiece(v) if T is None else T
        c = np.ascontiguousarray(self._stock_c_wp @ T[:3, :3].T + T[:3, 3])
        d, j = _k.stock_overlap(c, self._stock_h, np.ascontiguousarray(T[:3, :3]),
                                self._fixed_c_world, self._fixed_h)
        return float(d), int(j)

    def _boxes(self, v: np.ndarray, base_T_wp: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if base_T_wp is None:
            base_T_wp = self.base_T_world @ self.world_T_workpiece(v)
        R = base_T_wp[:3, :3]
        sc = self._stock_c_wp @ R.T + base_T_wp[:3, 3]
        c = np.ascontiguousarray(np.vstack([sc, self._fixed_c]))
        Rs = np.ascontiguousarray(np.concatenate([np.broadcast_to(R, self._stock_R_shape),
                                                  self._fixed_R]))
        return c, Rs, self._all_h

    # evaluation -------------------------------------------------------------------------
    def _placement_args(self, v: np.ndarray, status: int, P: PoseSet, exact: bool) -> tuple:
        """The arguments of ``_k.evaluate_placement`` (without its outputs). The matrix
        products are numpy's, as the former per-evaluation code computed them
        (``stock_corners_world``, ``stock_overlap_mm``, ``_boxes``), so the kernel's results
        are theirs bit for bit."""
        T = self.world_T_workpiece(v)
        base_T_wp = self.base_T_world @ T
        R, t = T[:3, :3].T, T[:3, 3]
        bR, bt = base_T_wp[:3, :3].T, base_T_wp[:3, 3]
        m = self._kernel_margins[bool(exact)]
        return (self._corners_wp @ R + t, self._ws_min, self._ws_max,
                self._stock_c_wp @ R + t, self._stock_h, self._fixed_c_world, self._fixed_h,
                self._stock_c_wp @ bR + bt, self._fixed_c, self._fixed_R, self._all_h,
                P.position_mm, P.tool_axis, P.wrench_wp, P.cut, P.max_step_rad, base_T_wp,
                T, self._ref, float(v[4]), int(status), *self._kernel_robot, *m[:4],
                *self._kernel_capsules, m[4], self._group_mask, 1 if exact else 0)

    def objective_violation(self, v: np.ndarray, status: int,
                            poses: PoseSet | None = None, *, exact: bool = False
                            ) -> tuple[float, float]:
        """(``objective_mm``, ``violation``) of :meth:`evaluate` with one status, without
        the per-pose details (the annealing's energy; the same numbers)."""
        P = self.poses if poses is None else poses
        r = _k.evaluate_placement(*self._placement_args(
            np.asarray(v, dtype=np.float64), status, P, exact), *_pose_outputs(len(P)))
        return r[4], r[3]

    def evaluate_poses(self, v: np.ndarray, status: int, poses: PoseSet | None = None,
                       *, exact: bool = False, T: np.ndarray | None = None) -> PoseEvaluation:
        P = self.poses if poses is None else poses
        o = self.options
        a = self._a
        n = len(P)
        # the optimisation's poses are some mm apart: they keep a band beyond the required
        # margins so that the poses between them (the fine check's) keep the margins too
        band_deg = 0.0 if exact else o.band_deg
        band_mm = 0.0 if exact else o.band_mm
        T = self.world_T_workpiece(v) if T is None else T
        base_T_wp = np.ascontiguousarray(self.base_T_world @ T)
        bc, bR, bh = self._boxes(v, base_T_wp)
        out = dict(axes=np.empty((n, 6)), code=np.empty(n, np.int64), viol=np.empty(n),
                   defl=np.empty(n), clr=np.empty(n), cap=np.empty(n, np.int64),
                   box=np.empty(n, np.int64), lim=np.empty(n), wr=np.empty(n),
                   el=np.empty(n), sh=np.empty(n))
        _k.evaluate_poses(
            P.position_mm, P.tool_axis, P.wrench_wp, P.cut, P.max_step_rad, base_T_wp,
            self._ref, float(v[4]), int(status), a["geo"], a["alpha"], a["xyz"], a["qidx"],
            a["qsign"], a["tcp"], a["stiffness"], a["ax_sign"], a["ax_off"], a["lo"],
            a["hi"], math.radians(o.limit_margin_deg + band_deg),
            math.radians(o.wrist_margin_deg + band_deg),
            math.radians(o.elbow_margin_deg + band_deg),
            float(o.shoulder_margin_mm + band_mm),
            self._cap_frame, self._cap_local, self._cap_radius, self._cap_group,
            bc, bR, bh, self._box_group, self._group_clearance + band_mm, self._group_mask,
            1 if exact else 0, out["axes"], out["code"], out["viol"], out["defl"],
            out["clr"], out["cap"], out["box"], out["lim"], out["wr"], out["el"], out["sh"])
        return PoseEvaluation(int(status), out["axes"], out["code"], out["viol"],
                              out["defl"], out["clr"], out["cap"], out["box"], out["lim"],
                              out["wr"], out["el"], out["sh"])

    def evaluate(self, v: np.ndarray, status: int | None = None,
                 poses: PoseSet | None = None, *, exact: bool = False) -> Evaluation:
        """The placement v with the given status, or the best of ``options.statuses``
        (feasible first, then the smaller objective, then the smaller violation).

        ``exact``: the final check's evaluation (exact smallest clearances, the required
        margins); otherwise the optimisation's (margins widened by the bands).

        The objective is the mean |dp| over the cutting poses (0 without any, inf when a
        pose is unreachable); the violation the mean graded violation of the poses plus a
        tenth of the workspace excess and of the stock's overlap with the fixed boxes
        (``_k.evaluate_placement`` computes all of it in one call)."""
        v = np.asarray(v, dtype=np.float64)
        P = self.poses if poses is None else poses
        best: Evaluation | None = None
        for st in ((status,) if status is not None else self.options.statuses):
            out = _pose_outputs(len(P))
            ws, ov, _, viol, f, fmax = _k.evaluate_placement(
                *self._placement_args(v, st, P, exact), *out)
            pe = PoseEvaluation(int(st), *out)
            e = Evaluation(v.copy(), int(st), f, fmax, viol, ws, ov, pe)
            if best is None or _better(e, best):
                best = e
        assert best is not None
        return best

    def energy(self, v: np.ndarray) -> tuple[float, float]:
        e = self.evaluate(v)
        return e.objective_mm, e.violation


def _pose_outputs(n: int) -> tuple[np.ndarray, ...]:
    """The per-pose output arrays of ``_k.evaluate_placement`` (PoseEvaluation's order)."""
    return (np.empty((n, 6)), np.empty(n, np.int64), np.empty(n), np.empty(n), np.empty(n),
            np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n),
            np.empty(n), np.empty(n))


def _better(a: Evaluation, b: Evaluation) -> bool:
    if a.feasible != b.feasible:
        return a.feasible
    if a.feasible:
        return a.objective_mm < b.objective_mm
    return a.violation < b.violation


# ----------------------------------------------------------------------------------------
# the stage
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlacementResult:
    problem: PlacementProblem = field(repr=False)
    v: np.ndarray
    status: int
    chosen: Evaluation = field(repr=False)
    default: Evaluation = field(repr=False)
    fine: Evaluation = field(repr=False)
    anneal: AnnealResult = field(repr=False)
    constraints: dict = field(default_factory=dict)
    start_status: tuple[int, ...] = ()

    @property
    def world_T_workpiece(self) -> np.ndarray:
        return self.problem.world_T_workpiece(self.v)

    def payload(self) -> dict:
        """The fields of placement.json (docs/artefacts.md)."""
        p = self.problem
        T = self.world_T_workpiece
        ch, de, fi = self.chosen, self.default, self.fine
        first = fi.poses.axes_rad[0] if len(fi.poses.axes_rad) else np.full(6, np.nan)
        gamma = math.degrees(float(self.v[3]))
        return {
            "world_T_workpiece": T,
            "x_mm": float(T[0, 3]), "y_mm": float(T[1, 3]), "z_mm": float(T[2, 3]),
            "gamma_deg": gamma,
            "tool_rotation_deg": math.degrees(float(self.v[4])),
            "stock_center_world_mm": [float(self.v[0]), float(self.v[1]),
                                      float(self.v[2])],
            "mean_deflection_mm": _num(ch.objective_mm),
            "max_deflection_mm": _num(ch.max_deflection_mm),
            "default": {
                "world_T_workpiece": p.world_T_workpiece(de.v),
                "stock_center_world_mm": [float(x) for x in de.v[:3]],
                "gamma_deg": math.degrees(float(de.v[3])),
                "tool_rotation_deg": math.degrees(float(de.v[4])),
                "feasible": de.feasible, "violation": de.violation, "status": de.status,
                "violations": _violation_summary(p, de, p.poses),
            },
            "default_mean_deflection_mm": _num(de.objective_mm),
            "default_max_deflection_mm": _num(de.max_deflection_mm),
            "gain_percent": (None if not (math.isfinite(de.objective_mm)
                                          and de.objective_mm > 0
                                          and math.isfinite(ch.objective_mm))
                             else 100.0 * (1.0 - ch.objective_mm / de.objective_mm)),
            "status": self.status, "status_bits": format(self.status, "03b"),
            "first_axes_deg": [_num(math.degrees(x)) for x in first],
            "starts": [dict(_start_dict(s), status=st)
                       for s, st in zip(self.anneal.starts, self.start_status)],
            "evaluations": self.anneal.evaluations,
            "poses": {"optimisation": len(p.poses), "cutting": int(p.poses.cut.sum()),
                      "fine_check": len(p.fine_poses) if p.fine_poses is not None else 0},
            "tool": p.tool.to_dict(),
            "stock_bbox_workpiece_mm": [p.stock_min_mm.tolist(), p.stock_max_mm.tolist()],
            "cell": p.cell.to_dict(),
            "capsules": [{"name": c[0], "radius_mm": c[5],
                          "group": ("robot", "tool shank", "tool flutes")[c[6]]}
                         for c in p.capsules],
            "constraints": self.constraints,
        }


UNITS = {
    "world_T_workpiece": "4x4, mm (p_world = world_T_workpiece @ p_workpiece)",
    "x_mm": "mm, world", "y_mm": "mm, world", "z_mm": "mm, world",
    "gamma_deg": "deg about Z0", "tool_rotation_deg": "deg about the tool axis",
    "stock_center_world_mm": "mm, world (stock bounding box: centre x, y; bottom z)",
    "mean_deflection_mm": "mm", "max_deflection_mm": "mm",
    "default_mean_deflection_mm": "mm", "default_max_deflection_mm": "mm",
    "gain_percent": "%", "first_axes_deg": "deg (KUKA A1..A6)",
}


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _start_dict(s) -> dict:
    v0, v = list(s.v0), list(s.v)
    conv = lambda w: [w[0], w[1], w[2], math.degrees(w[3]), math.degrees(w[4])]  # noqa: E731
    return {"start": s.start, "v0": conv(v0), "v": conv(v),
            "variables": ["x_mm", "y_mm", "z_mm", "gamma_deg", "tool_rotation_deg"],
            "mean_deflection_mm": _num(s.objective), "violation": s.violation,
            "feasible": s.feasible, "evaluations": s.evaluations}


def _violation_summary(p: PlacementProblem, e: Evaluation, P: PoseSet) -> list[dict]:
    out = []
    for bit, kind, what in _CODE_NAMES:
        hit = np.nonzero(e.poses.code & bit)[0]
        if len(hit):
            out.append({"kind": kind, "poses": int(len(hit)), "first_line": int(P.line[hit[0]])})
    if e.workspace_excess_mm > 0:
        out.append({"kind": "workspace", "excess_mm": e.workspace_excess_mm})
    if e.stock_overlap_mm > 0:
        out.append({"kind": "stock_overlap", "depth_mm": e.stock_overlap_mm})
    return out


def findings(p: PlacementProblem, e: Evaluation, P: PoseSet) -> list[Finding]:
    """Every constraint a placement violates on a pose set, each at its first offending
    move's APT line."""
    out: list[Finding] = []
    pe = e.poses
    names = [a.name for a in p.robot.description.axes]
    lo, hi = np.degrees(p.robot.axes_min_rad), np.degrees(p.robot.axes_max_rad)
    o = p.options
    for bit, kind, what in _CODE_NAMES:
        hit = np.nonzero(pe.code & bit)[0]
        if not len(hit):
            continue
        i = int(hit[0])
        extra = f" ({len(hit)} of {len(P)} poses)"
        if bit == _k.CODE_UNREACHABLE:
            msg = "the pose is out of the arm's reach"
        elif bit == _k.CODE_LIMIT:
            a = np.degrees(pe.axes_rad[i])
            m = np.minimum(a - lo, hi - a)
            j = int(np.argmin(m))
            msg = (f"{names[j]} = {a[j]:.1f} deg is {m[j]:.1f} deg from its limit "
                   f"[{lo[j]:.0f}, {hi[j]:.0f}] (margin {o.limit_margin_deg:g} deg)")
        elif bit == _k.CODE_WRIST:
            msg = (f"wrist singularity: |A5| = {math.degrees(pe.wrist_rad[i]):.1f} deg "
                   f"< {o.wrist_margin_deg:g} deg")
        elif bit == _k.CODE_ELBOW:
            msg = (f"elbow singularity: {math.degrees(pe.elbow_rad[i]):.1f} deg from the "
                   f"stretched arm < {o.elbow_margin_deg:g} deg")
        elif bit == _k.CODE_SHOULDER:
            msg = (f"shoulder singularity: wrist centre {pe.shoulder_mm[i]:.0f} mm from "
                   f"the A1 axis < {o.shoulder_margin_mm:g} mm")
        elif bit == _k.CODE_COLLISION:
            k, b = int(pe.clearance_capsule[i]), int(pe.clearance_box[i])
            need = p._group_clearance[p._cap_group[k]]
            msg = (f"collision: {p.capsule_names[k]} is {pe.clearance_mm[i] + need:.2f} mm "
                   f"from {p.box_names[b]} (needs {need:g} mm)")
        else:
            a = np.degrees(pe.axes_rad)
            d = np.abs(a[i] - a[i - 1])
            j = int(np.argmax(d))
            msg = (f"{names[j]} jumps by {d[j]:.1f} deg between neighbouring samples "
                   f"(allowed {math.degrees(P.max_step_rad[i]):.1f} deg)")
        out.append(Finding(kind, msg + extra, int(P.line[i])))
    if e.workspace_excess_mm > 0:
        ws = p.cell.workspace
        out.append(Finding("workspace", f"the stock's bounding box leaves the workspace box "
                           f"{list(ws.min_mm)} .. {list(ws.max_mm)} mm (by "
                           f"{e.workspace_excess_mm:.1f} mm summed over its corners)"))
    if e.stock_overlap_mm > 0:
        _, j = p.stock_overlap_mm(e.v)
        out.append(Finding("collision", f"the stock overlaps {p._fixed_boxes[j].name} by "
                           f"{e.stock_overlap_mm:.1f} mm"))
    return out


def constraint_report(p: PlacementProblem, e: Evaluation, P: PoseSet) -> dict:
    """The final check's figures: worst margins over the fine poses and what failed."""
    pe = e.poses
    ok = ~np.isnan(pe.limit_margin_rad)

    def mn(x: np.ndarray, deg: bool = False) -> float | None:
        if not ok.any():
            return None
        m = float(np.min(x[ok]))
        return math.degrees(m) if deg else m

    k = int(np.argmin(np.where(np.isfinite(pe.clearance_mm), pe.clearance_mm, np.inf)))
    o = p.options
    clr = float(pe.clearance_mm[k]) if np.isfinite(pe.clearance_mm[k]) else None
    return {
        "feasible": e.feasible,
        "poses": len(P), "step_mm": o.fine_step_mm,
        "status": e.status,
        "reachable": bool(not np.any(pe.code & _k.CODE_UNREACHABLE)),
        "min_limit_margin_deg": mn(pe.limit_margin_rad, True),
        "limit_margin_required_deg": o.limit_margin_deg,
        "min_wrist_deg": mn(pe.wrist_rad, True), "wrist_required_deg": o.wrist_margin_deg,
        "min_elbow_deg": mn(pe.elbow_rad, True), "elbow_required_deg": o.elbow_margin_deg,
        "min_shoulder_mm": mn(pe.shoulder_mm),
        "shoulder_required_mm": o.shoulder_margin_mm,
        "min_clearance_excess_mm": clr,
        "min_clearance_between": (None if clr is None else
                                  [p.capsule_names[int(pe.clearance_capsule[k])],
                                   p.box_names[int(pe.clearance_box[k])]]),
        "workspace_excess_mm": e.workspace_excess_mm,
        "stock_overlap_mm": e.stock_overlap_mm,
        "findings": [f.to_dict() for f in findings(p, e, P)],
    }


def reach_radius_mm(robot: RobotModel) -> float:
    """An upper bound on the distance of any TCP the arm reaches from the point of the A1
    axis at the height of frame 1 (base frame): the shoulder offset, the link arm, the
    arm to the wrist centre, the wrist centre to the flange and the flange to the TCP, end
    to end (the triangle inequality; the IK's reach test is ``|u| <= |l2| + |w4|``)."""
    g = _geometry(robot)
    return float(np.linalg.norm(g.t12) + np.linalg.norm(g.l2) + np.linalg.norm(g.w4)
                 + abs(g.d8) + np.linalg.norm(robot.tcp_offset_mm))


def _workspace_reasons(size: np.ndarray, ws) -> list[str]:
    """Why a stock of bounding-box size (x, y, z) cannot lie inside the workspace box at
    any rotation about Z0 (tested every 0.5 deg; the bounding box of a rotated rectangle is
    smallest at one of these to within 0.5 deg of rotation); empty when it can."""
    room = np.asarray(ws.max_mm) - np.asarray(ws.min_mm)
    g = np.radians(np.arange(0.0, 90.0 + 1e-9, 0.5))
    ex = size[0] * np.abs(np.cos(g)) + size[1] * np.abs(np.sin(g))
    ey = size[0] * np.abs(np.sin(g)) + size[1] * np.abs(np.cos(g))
    fits_xy = np.any((ex <= room[0]) & (ey <= room[1]))
    reasons = []
    if size[2] > room[2]:
        reasons.append(f"the stock is {size[2]:.1f} mm high, the workspace box {room[2]:.1f} mm")
    if not fits_xy:
        reasons.append(f"the stock's {size[0]:.1f} x {size[1]:.1f} mm footprint does not fit "
                       f"the workspace box's {room[0]:.1f} x {room[1]:.1f} mm at any "
                       "rotation about Z0")
    return reasons


def _far_pair(points: np.ndarray) -> tuple[int, int, float]:
    """Two points far apart (from the first point to the farthest, then to the farthest
    from that one: a lower bound on the set's diameter, at least half of it)."""
    i = int(np.argmax(np.sum((points - points[0]) ** 2, axis=1)))
    d2 = np.sum((points - points[i]) ** 2, axis=1)
    j = int(np.argmax(d2))
    return i, j, float(math.sqrt(d2[j]))


def check_fits(robot: RobotModel, cell: Cell, tp: Toolpath) -> None:
    """The quick necessary checks before anything is computed: raise UnsafeJobError (exit
    1) when no placement can exist because

    - the stock's bounding box does not fit the workspace box at any rotation about Z0, or
    - two points of the path are farther apart than the diameter of the ball that holds
      every TCP the arm reaches (:func:`reach_radius_mm`): no rigid placement brings both
      within reach.

    Both are necessary conditions only; passing them does not mean that a placement exists.
    Cost: linear in the number of path points."""
    stock = stock_boxes(tp)
    lo = np.array([b.min_mm for b in stock]).min(axis=0)
    hi = np.array([b.max_mm for b in stock]).max(axis=0)
    ws = cell.workspace
    findings_: list[Finding] = [Finding("workspace", r) for r in _workspace_reasons(hi - lo, ws)]
    head = ("the job cannot be placed: it is too large for the cell's workspace box "
            f"{list(ws.min_mm)} .. {list(ws.max_mm)} mm")
    pts = np.asarray(tp.position_mm, dtype=np.float64)
    if len(pts) >= 2:
        R = reach_radius_mm(robot)
        i, j, d = _far_pair(pts)
        if d > 2.0 * R:
            findings_.append(Finding(
                "reach", f"the path's points at APT lines {int(tp.line[i])} and "
                f"{int(tp.line[j])} are {d:.0f} mm apart; the arm reaches no farther than "
                f"{R:.0f} mm from its shoulder, so no placement brings both within reach",
                int(tp.line[j])))
            if len(findings_) == 1:
                head = "the job cannot be placed: the path is longer than the robot's reach"
    if findings_:
        raise UnsafeJobError(head, findings_)


def check_fits_workspace(p: PlacementProblem) -> None:
    """Raise UnsafeJobError when the stock cannot lie inside the workspace box at any
    rotation about Z0 (see :func:`_workspace_reasons`)."""
    ws = p.cell.workspace
    reasons = _workspace_reasons(p.stock_max_mm - p.stock_min_mm, ws)
    if reasons:
        raise UnsafeJobError(
            "the job cannot be placed: it is too large for the cell's workspace box "
            f"{list(ws.min_mm)} .. {list(ws.max_mm)} mm",
            [Finding("workspace", r) for r in reasons])


WrenchFn = Callable[[PathSamples], np.ndarray]


def thin_samples(s: PathSamples, step_mm: float) -> PathSamples:
    """One sample per ``step_mm`` of path length (the first in each interval
    ``[k step, (k+1) step)`` of ``s_mm``, and the last sample): ``sample_path`` keeps every
    move's end, so a CAM program of short moves (a 5-axis finish, arcs) would otherwise give
    a pose per point; placement's objective is the paper's mean over poses every 10 mm.
    Samples already about ``step_mm`` apart are all kept. The final check uses every
    sample."""
    n = len(s)
    if n <= 2:
        return s
    b = np.floor(np.asarray(s.s_mm) / step_mm + 1e-9)
    keep = np.r_[True, b[1:] != b[:-1]]
    keep[-1] = True
    return PathSamples(*(np.asarray(getattr(s, f.name))[keep]
                         for f in dataclasses.fields(PathSamples)))


def build_problem(robot: RobotModel, cell: Cell, tp: Toolpath,
                  wrench_fn: WrenchFn | None, options: PlacementOptions = PlacementOptions()
                  ) -> PlacementProblem:
    """The placement problem of a job: poses every ``options.step_mm`` on rapid and feed
    moves with ``wrench_fn(samples)`` (n, 6) wrenches (workpiece axes, load on the tool;
    zeros if None), and the fine poses (every ``fine_step_mm``) of the final check."""
    check_fits(robot, cell, tp)
    kinds = (KIND_RAPID, KIND_FEED)
    s = thin_samples(sample_path(tp, options.step_mm, kinds=kinds), options.step_mm)
    if len(s) == 0:
        raise InputError("the program has no moves to place", file=tp.source)
    w = None if wrench_fn is None else np.asarray(wrench_fn(s), dtype=np.float64)
    fine = sample_path(tp, options.fine_step_mm, kinds=kinds)
    return PlacementProblem(robot, cell, stock_boxes(tp), tool_geometry(tp, robot),
                            pose_set(s, w, options), options, pose_set(fine, None, options))


def solve(problem: PlacementProblem, *, progress: Callable[[int, int], None] | None = None,
          bounds: tuple[np.ndarray, np.ndarray] | None = None) -> PlacementResult:
    """Anneal, then confirm at fine resolution. Raises UnsafeJobError (exit 1) when no
    feasible placement was found, with the findings of the least infeasible one.

    ``bounds`` (lo, hi) replaces the problem's variable bounds (lo == hi fixes a
    variable); the default placement is projected into them."""
    p = problem
    o = p.options
    check_fits_workspace(p)
    lo, hi = (p.lo, p.hi) if bounds is None else (np.asarray(bounds[0], dtype=np.float64),
                                                  np.asarray(bounds[1], dtype=np.float64))
    default = p.evaluate(p.v_from_default())
    v0 = p.v_from_default()
    v0 = np.where(p.periodic, v0, np.clip(v0, lo, hi))
    v0[p.periodic & (lo == hi)] = lo[p.periodic & (lo == hi)]
    done = [0]
    total = o.starts * (o.iterations + o.polish)
    # the starts are shared out over the KUKA statuses (a discrete choice: each start
    # anneals with one status, the default placement starts every status's first run)
    results = []
    start_status: list[int] = []
    n_st = len(o.statuses)
    for i, st in enumerate(o.statuses):
        n_i = o.starts // n_st + (1 if i < o.starts % n_st else 0)
        if n_i == 0:
            continue

        def energy(v: np.ndarray, st: int = st) -> tuple[float, float]:
            done[0] += 1
            if progress is not None and done[0] % 100 == 0:
                progress(min(done[0], total), total)
            return p.objective_violation(v, st)

        r = anneal(energy, lo, hi, periodic=p.periodic, seed=o.seed * n_st + i,
                   starts=n_i, iterations=o.iterations, initial=[v0], polish=o.polish)
        results.extend(r.starts)
        start_status.extend([st] * n_i)
    starts = tuple(dataclasses.replace(r, start=k) for k, r in enumerate(results))
    best = min(starts, key=lambda r: (r.violation > 0, r.violation, r.objective))
    res = AnnealResult(best, starts)
    # every start's end point is checked at fine resolution; the best that passes is
    # chosen. Where a start with a better objective failed the fine check, the fine poses
    # that failed join the optimisation's poses (as constraints only: the objective stays
    # the mean over the step_mm poses) and those starts are polished again from where they
    # ended, at most ``fine_rounds`` times.
    p_opt = p
    added = 0
    rounds = 0
    while True:
        checked = []
        for s in res.starts:
            v = np.array(s.v)
            ev = p_opt.evaluate(v, start_status[s.start])
            fe = p.evaluate(v, ev.status, p.fine_poses, exact=True)
            checked.append((s, ev, fe))
        passing = [c for c in checked if c[1].feasible and c[2].feasible]
        best_f = min((c[1].objective_mm for c in passing), default=math.inf)
        retry = [c for c in checked if c[1].feasible and not c[2].feasible
                 and c[1].objective_mm < best_f]
        if not retry or rounds >= o.fine_rounds:
            break
        rounds += 1
        bad = sorted({int(i) for c in retry for i in np.nonzero(c[2].poses.code)[0]})
        extra = subset_poses(p.fine_poses, np.array(bad))
        added += len(extra)
        p_opt = PlacementProblem(p.robot, p.cell, p.stock, p.tool,
                                 merge_poses(p_opt.poses, extra, o), o, p.fine_poses)
        again = {c[0].start for c in retry}
        polished = []
        for s in res.starts:
            if s.start not in again:
                polished.append(s)
                continue
            st = start_status[s.start]

            def energy2(v: np.ndarray, st: int = st) -> tuple[float, float]:
                return p_opt.objective_violation(v, st)

            r = compass(energy2, np.array(s.v), lo, hi, periodic=p.periodic,
                        budget=max(o.polish, 100), start=s.start)
            polished.append(dataclasses.replace(r, v0=s.v0,
                                                evaluations=s.evaluations + r.evaluations))
        starts = tuple(polished)
        best = min(starts, key=lambda r: (r.violation > 0, r.violation, r.objective))
        res = AnnealResult(best, starts)
    band_ok = bool(passing)
    if not passing:
        # the bands (margins widened while optimising) fail where the exact check passes:
        # e.g. a holder 24.5 mm above the stock at every placement, 20 mm required, 25 mm
        # with the band. The exact check, on the fine and on the optimisation's poses, is
        # the authority; such a start is accepted (``band_feasible`` false in the report).
        passing = [c for c in checked if c[2].feasible
                   and p.evaluate(np.array(c[0].v), c[1].status, p.poses,
                                  exact=True).feasible]
    if passing:
        _, chosen, fine_eval = min(passing, key=lambda c: c[1].objective_mm)
    else:  # the least infeasible, for the report
        _, chosen, fine_eval = min(checked, key=lambda c: (
            not c[1].feasible, c[1].violation + c[2].violation, c[1].objective_mm))
    if progress is not None:
        progress(total, total)
    report = constraint_report(p, fine_eval, p.fine_poses)
    report["band_feasible"] = band_ok
    if not passing:
        f = findings(p, fine_eval, p.fine_poses)
        if not f:
            f = findings(p, chosen, p.poses)
        raise UnsafeJobError(
            f"no feasible placement found ({o.starts} starts x {o.iterations} iterations, "
            f"seed {o.seed}); the least infeasible one violates:", f)
    report["refinement_rounds"] = rounds
    report["fine_poses_added_to_optimisation"] = added
    return PlacementResult(p, chosen.v, chosen.status, chosen, default, fine_eval, res,
                           report, tuple(start_status))


def place(robot: RobotModel, cell: Cell, tp: Toolpath, wrench_fn: WrenchFn | None,
          options: PlacementOptions = PlacementOptions(), *,
          progress: Callable[[int, int], None] | None = None) -> PlacementResult:
    """The placement stage: :func:`build_problem` then :func:`solve`."""
    return solve(build_problem(robot, cell, tp, wrench_fn, options), progress=progress)


def objective_map(p: PlacementProblem, v: np.ndarray, status: int, nx: int = 40,
                  ny: int = 40) -> dict[str, np.ndarray]:
    """The objective over the workspace's x-y at the z, gamma and spin of ``v`` with one
    status: x (nx,), y (ny,), mean |dp| (ny, nx; NaN where infeasible), and masks of the
    unreachable and the otherwise infeasible cells."""
    xs = np.linspace(p.lo[0], p.hi[0], nx)
    ys = np.linspace(p.lo[1], p.hi[1], ny)
    f = np.full((ny, nx), np.nan)
    unreach = np.zeros((ny, nx), bool)
    infeas = np.zeros((ny, nx), bool)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            # the objective is inf exactly where a pose is unreachable (evaluate)
            obj, viol = p.objective_violation(np.array([x, y, v[2], v[3], v[4]]), status)
            if math.isinf(obj):
                unreach[j, i] = True
            elif viol != 0.0:
                infeas[j, i] = True
            if math.isfinite(obj):
                f[j, i] = obj
    return {"x_mm": xs, "y_mm": ys, "mean_deflection_mm": f, "unreachable": unreach,
            "infeasible": infeas}


def with_options(p: PlacementProblem, **changes) -> PlacementProblem:
    """The same problem with changed options (poses unchanged)."""
    return PlacementProblem(p.robot, p.cell, p.stock, p.tool, p.poses,
                            replace(p.options, **changes), p.fine_poses)
