"""Engagement maps: where the tool envelope meets material it has not yet removed.

THE INTERFACE (agreed with the force model; also in docs/voxels.md)
-------------------------------------------------------------------
An engagement map is a bool array ``material[n_angle, n_s]``:

- angle bin ``k`` covers ``[k*dphi, (k+1)*dphi)``, the angle measured in the tool frame from
  its +x axis counterclockwise about +z, z being the tool axis from the tip to the spindle;
- s bin ``j`` covers ``[j*ds, (j+1)*ds)`` of ToolShape's profile arc length ``s`` (0 at the
  tip on the axis, along the bottom face, the corner, then up the lateral face);
- defaults dphi = 1 deg (``n_angle = 360``), ds = 0.1 mm; ``n_s = ceil(s_max / ds)``;
- the tool frame is ``tool_frame(axis, x_ref)``: a 3x3 rotation whose columns are the tool
  x, y, z axes in the workpiece frame (z = axis, x = x_ref made orthogonal to it). Each step
  records the ``x_ref`` it used.

The force model, at spindle angle phi, looks up a flute segment of tool-frame angle theta_i
and arc length s_i at ``material[bin(theta_i - phi), floor(s_i / ds)]``, with
``bin(a) = floor((a mod 2 pi) / dphi)``. Step k's map is taken at the end pose of step k,
after its sweep is removed: it is the material the tool cuts from there on, so it belongs to
the force steps of the interval that follows (t_k, t_k + dt_s[k + 1]].

How a cell is sampled
---------------------
Cell (k, j) is 1 when, at the bin centres phi_k = (k + 1/2) dphi and s_j = (j + 1/2) ds (s
clipped to s_max), with P the envelope surface point and n its outward normal:

1. the envelope point moves into the outside: ``(v + omega x (P - tip)) . n > 0``, v the tip
   velocity and omega the angular velocity of the tool axis (when the pose does not move,
   this test is skipped and the map shows contact on every side);
2. the voxel that holds ``Q = P + eps * n`` is material, eps = one voxel edge by default.

Why: the map is taken after the volume step's sweep has been removed, so material on the
envelope itself is gone. Q's voxel centre lies within sqrt(3)/2 * h of Q, hence at least
``eps - sqrt(3)/2 h > 0`` outside the (convex) envelope: it cannot have been removed by the
current pose, and it is at most ``eps + sqrt(3)/2 h`` (about 1.9 voxels) away from the
surface, i.e. it is the material the surface moves into during the next steps. Test 1 keeps
only the part of the surface that advances into the stock (the half that cuts): in a full slot
the walls behind the tool and the floor under a horizontally fed flat end mill touch the
envelope but are not cut, and the map says 0 there, which is what the force model needs
(it would find h <= 0 there anyway).

Volume step
-----------
The voxel model is updated, and a map taken, every volume step: a step of
``volume_step_mm`` (default h/2, half a voxel edge) of the largest displacement of any point
of the cutting part (tip translation plus axis rotation times the flute length). Engagement
read from voxels changes only when the front crosses a voxel, so a step of half a voxel
samples every such change at least twice (finer steps add no geometric information), while
being about 300 force steps long at typical feeds (360 steps per revolution).

Derived per step: removed volume (and MRR = volume / dt), axial depth ``ap`` (tool-z extent of
the engaged cells, bin edges), radial depth ``ae`` (extent of the engaged cells across the
feed direction, in the plane normal to the axis), and the longest engaged arc of the corner and
lateral rows as (start, end) counterclockwise angles; entry and exit follow from the spindle
sense (see :func:`entry_exit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from robomill.cutting import ToolShape
from robomill.toolpath import KIND_RAPID, KIND_START, Toolpath

from . import _engagement_kernels as EK, _voxel_kernels as VK
from .voxels import VoxelGrid, tool_pieces


@dataclass(frozen=True)
class EngagementConfig:
    """Resolution of the maps and of the volume steps. None means the default in terms of
    the voxel edge h: volume step h/2, sample offset h."""

    angle_step_rad: float = math.radians(1.0)
    s_step_mm: float = 0.1
    volume_step_mm: float | None = None
    sample_offset_mm: float | None = None
    rapid_mm_min: float = 30000.0  # speed assumed for rapid moves (only for t and MRR)

    def n_angle(self) -> int:
        n = 2.0 * math.pi / self.angle_step_rad
        if not (self.angle_step_rad > 0 and abs(n - round(n)) < 1e-6):
            raise ValueError(f"angle step {self.angle_step_rad} rad must divide 2 pi")
        return int(round(n))

    def n_s(self, shape: ToolShape) -> int:
        if not self.s_step_mm > 0:
            raise ValueError("s step must be > 0")
        return int(math.ceil(shape.s_max / self.s_step_mm - 1e-9))

    def step_mm(self, voxel_mm: float) -> float:
        return 0.5 * voxel_mm if self.volume_step_mm is None else float(self.volume_step_mm)

    def offset_mm(self, voxel_mm: float) -> float:
        return voxel_mm if self.sample_offset_mm is None else float(self.sample_offset_mm)


def tool_frame(axis, x_ref) -> np.ndarray:
    """3x3 rotation, columns the tool x, y, z axes in the workpiece frame: z = axis, x =
    x_ref minus its component along z, normalised; y = z x x."""
    z = np.asarray(axis, dtype=np.float64).reshape(3)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_ref, dtype=np.float64).reshape(3)
    x = x - np.dot(x, z) * z
    nx = np.linalg.norm(x)
    if not nx > 1e-9:
        raise ValueError(f"x_ref {x_ref} is parallel to the tool axis {axis}")
    x = x / nx
    return np.column_stack([x, np.cross(z, x), z])


def default_x_ref(axes) -> np.ndarray:
    """Workpiece +X, or +Y where the axis is within about 6 deg of X."""
    a = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    out = np.zeros_like(a)
    near_x = np.abs(a[:, 0]) / np.linalg.norm(a, axis=1) > 0.995
    out[~near_x, 0] = 1.0
    out[near_x, 1] = 1.0
    return out


def angle_bin(angle_rad, angle_step_rad: float = math.radians(1.0)):
    """Index of the angle bin holding ``angle_rad`` (any real angle)."""
    n = int(round(2 * math.pi / angle_step_rad))
    a = np.mod(np.asarray(angle_rad, dtype=np.float64), 2 * math.pi)
    return np.minimum((a / angle_step_rad).astype(np.int64), n - 1)


def entry_exit(arc_start_rad, arc_end_rad, spindle_dir: int):
    """Entry and exit angles of a flute from the engaged arc (ccw start, end): a clockwise
    spindle seen from the spindle (M03, spindle_dir = +1) turns a flute clockwise about +z,
    so it enters at the arc's end and leaves at its start; reversed for -1."""
    if spindle_dir >= 0:
        return arc_end_rad, arc_start_rad
    return arc_start_rad, arc_end_rad


@dataclass(frozen=True)
class Steps:
    """Volume steps: the tool tip moves from c0 to c1 with the axis going from axis0 to axis1
    (held at axis1 in the sweep). ``move`` is the toolpath point that ends the step's move."""

    c0: np.ndarray
    c1: np.ndarray
    axis0: np.ndarray
    axis1: np.ndarray
    x_ref: np.ndarray
    velocity_mm_s: np.ndarray
    omega_rad_s: np.ndarray
    dt_s: np.ndarray
    move: np.ndarray
    feed: np.ndarray  # True on feed moves, False on rapids
    tool_index: np.ndarray

    def __len__(self) -> int:
        return len(self.c0)

    def select(self, m) -> "Steps":
        return Steps(*(np.ascontiguousarray(getattr(self, f)[m]) for f in _STEP_FIELDS))


_STEP_FIELDS = ("c0", "c1", "axis0", "axis1", "x_ref", "velocity_mm_s", "omega_rad_s", "dt_s",
                "move", "feed", "tool_index")


def plan_steps(toolpath: Toolpath, step_mm: float, lever_mm: float | Sequence[float],
               rapid_mm_min: float = 30000.0, rapid_step_mm: float | None = None, *,
               whole_translations: bool = False) -> Steps:
    """Cut every move into n equal steps, n = ceil(max(|dp|, dtheta * lever) / step_mm):
    the tip is interpolated linearly, the axis by spherical interpolation (dtheta = the angle
    between the end axes, lever = the flute length of the move's tool, so no cutting point
    moves more than step_mm per step).

    Rapid moves use ``rapid_step_mm`` instead (None: a 3-axis rapid is one step, whose sweep
    is still removed exactly; a rapid that turns the axis is stepped at step_mm). A rapid is
    not meant to cut: its removed volume is what the simulate stage reports as a collision
    of the tool with the stock.

    ``whole_translations``: every move that does not turn the axis is one step, like a
    3-axis rapid (for a removal without engagement maps, e.g. the validation's walls: the
    sweep of a translation is exact whatever its length, so it removes the voxels the finer
    steps remove, up to round-off on the envelope's surface; tested)."""
    if not step_mm > 0:
        raise ValueError("volume step must be > 0")
    P, A = toolpath.position_mm, toolpath.tool_axis
    n = len(toolpath)
    lever = np.broadcast_to(np.asarray(lever_mm, dtype=np.float64), (max(len(toolpath.tools), 1),))
    if n < 2:
        return _no_steps()
    # per move i = 1 .. n-1, whole arrays; each quantity is computed with the same operations
    # in the same order as a loop over the moves would (a norm or dot of a 3-vector as the
    # sequential sum x0*y0 + x1*y1 + x2*y2, as np.linalg.norm and np.dot of one vector
    # are), so the steps are bit for bit those of a loop over the moves (tests/test_plan_steps.py)
    An = A / np.sqrt(A[:, 0] * A[:, 0] + A[:, 1] * A[:, 1] + A[:, 2] * A[:, 2])[:, None]
    a0, a1 = An[:-1], An[1:]
    p0, p1 = P[:-1], P[1:]
    dp = p1 - p0
    L = np.sqrt(dp[:, 0] * dp[:, 0] + dp[:, 1] * dp[:, 1] + dp[:, 2] * dp[:, 2])
    cos = a0[:, 0] * a1[:, 0] + a0[:, 1] * a1[:, 1] + a0[:, 2] * a1[:, 2]
    th = np.zeros(n - 1)
    turn = np.flatnonzero(cos < 1.0)
    th[turn] = [math.acos(max(-1.0, float(c))) for c in cos[turn]]
    ti = np.asarray(toolpath.tool_index[1:], dtype=np.int64)
    lev = np.where(ti >= 0, lever[np.maximum(ti, 0)], lever[0])
    disp = np.maximum(L, th * lev)
    kind = np.asarray(toolpath.kind[1:])
    feed = np.asarray(toolpath.feed_mm_min[1:], dtype=np.float64)
    keep = (kind != KIND_START) & (disp > 1e-12)
    rapid = (kind == KIND_RAPID) | ~np.isfinite(feed)
    turns = th > 1e-12
    if rapid_step_mm is not None:
        st = np.where(rapid, float(rapid_step_mm), step_mm)
    else:
        st = np.where(rapid, np.where(turns, step_mm, math.inf), step_mm)
    if whole_translations:
        st = np.where(turns, st, math.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.where(np.isfinite(st), np.maximum(1, np.ceil(disp / st - 1e-9)), 1.0)
    mv = np.flatnonzero(keep)
    if not len(mv):
        return _no_steps()
    m = m[mv].astype(np.int64)
    speed = np.where(rapid[mv], rapid_mm_min, feed[mv]) / 60.0
    dur = disp[mv] / speed
    # step k (1 .. m) of its move: t = k / m at its end, (k - 1) / m at its start
    rep = np.repeat(np.arange(len(mv)), m)
    first = np.cumsum(m) - m
    k1 = (np.arange(len(rep)) - first[rep] + 1).astype(np.float64)
    mr = m[rep].astype(np.float64)
    t0, t1 = (k1 - 1.0) / mr, k1 / mr
    P0, D = p0[mv][rep], dp[mv][rep]
    c0 = P0 + t0[:, None] * D
    c1 = P0 + t1[:, None] * D
    axis0 = a0[mv][rep].copy()
    axis1 = axis0.copy()
    omega = np.zeros((len(mv), 3))
    for q in np.flatnonzero(turns[mv]):  # spherical interpolation where the axis turns
        i = mv[q]
        thq = float(th[i])
        sq = math.sin(thq)
        t = np.arange(m[q] + 1) / m[q]
        ax = (np.sin((1 - t) * thq)[:, None] * a0[i] + np.sin(t * thq)[:, None] * a1[i]) / sq
        lo = first[q]
        axis0[lo:lo + m[q]] = ax[:-1]
        axis1[lo:lo + m[q]] = ax[1:]
        rot = np.cross(a0[i], a1[i])
        nrm = np.linalg.norm(rot)
        rot = rot / nrm if nrm > 1e-15 else np.zeros(3)
        omega[q] = rot * thq / dur[q]
    return Steps(c0=c0, c1=c1, axis0=axis0, axis1=axis1,
                 x_ref=np.ascontiguousarray(default_x_ref(axis1)),
                 velocity_mm_s=np.ascontiguousarray((dp[mv] / dur[:, None])[rep]),
                 omega_rad_s=np.ascontiguousarray(omega[rep]),
                 dt_s=(dur / m)[rep], move=(mv + 1)[rep].astype(np.int64),
                 feed=~rapid[mv][rep], tool_index=ti[mv][rep].astype(np.int64))


def _no_steps() -> Steps:
    e3 = np.zeros((0, 3))
    return Steps(e3, e3, e3, e3, e3, e3, e3, np.zeros(0), np.zeros(0, np.int64),
                 np.zeros(0, bool), np.zeros(0, np.int64))


@dataclass
class _Profile:
    prof: np.ndarray
    zedge: np.ndarray
    cphi: np.ndarray
    sphi: np.ndarray
    cedge: np.ndarray
    sedge: np.ndarray
    j_lat: int  # first s bin whose centre is on the lateral face


def _profile(shape: ToolShape, cfg: EngagementConfig) -> _Profile:
    na, ns = cfg.n_angle(), cfg.n_s(shape)
    ds = cfg.s_step_mm
    rho, z, nr, nz = shape.profile((np.arange(ns) + 0.5) * ds)
    _, zedge, _, _ = shape.profile(np.arange(ns + 1) * ds)
    phi = (np.arange(na) + 0.5) * cfg.angle_step_rad
    edge = np.arange(na + 1) * cfg.angle_step_rad
    return _Profile(np.ascontiguousarray(np.stack([rho, z, nr, nz], axis=1)),
                    np.ascontiguousarray(zedge), np.cos(phi), np.sin(phi), np.cos(edge),
                    np.sin(edge), _first_lateral(nr, nz))


def _first_lateral(nr: np.ndarray, nz: np.ndarray) -> int:
    lat = (nr == 1.0) & (nz == 0.0)
    bad = np.flatnonzero(~lat)
    return int(bad[-1] + 1) if len(bad) else 0


@dataclass(frozen=True)
class EngagementStats:
    """Per-step results (arrays over the steps): removed volume mm^3, MRR mm^3/s, engaged
    cells, ap and ae in mm, engaged arc (ccw start, end) in rad."""

    removed_mm3: np.ndarray
    mrr_mm3_s: np.ndarray
    cells: np.ndarray
    ap_mm: np.ndarray
    ae_mm: np.ndarray
    arc_start_rad: np.ndarray
    arc_end_rad: np.ndarray

    @staticmethod
    def from_raw(raw: np.ndarray, voxel_mm: float, dt_s: np.ndarray) -> "EngagementStats":
        vol = raw[:, EK.S_REMOVED] * voxel_mm ** 3
        with np.errstate(divide="ignore", invalid="ignore"):
            mrr = np.where(dt_s > 0, vol / dt_s, np.nan)
        return EngagementStats(vol, mrr, raw[:, EK.S_CELLS].astype(np.int64), raw[:, EK.S_AP],
                               raw[:, EK.S_AE], raw[:, EK.S_ARC0], raw[:, EK.S_ARC1])


@dataclass(frozen=True)
class EngagementChunk:
    """Maps of steps ``first .. first + len(material) - 1``. ``material`` is a view of a
    buffer reused by the next chunk: copy it to keep it."""

    first: int
    material: np.ndarray
    stats: EngagementStats


def run_steps(grid: VoxelGrid, shape: ToolShape, steps: Steps,
              cfg: EngagementConfig = EngagementConfig(), *, chunk: int = 256,
              remove: bool = True) -> Iterator[EngagementChunk]:
    """Remove the steps' sweeps from ``grid`` and yield their engagement maps, chunk by
    chunk (the map of a step is taken after its sweep is removed, at its end pose)."""
    pr = _profile(shape, cfg)
    na, ns = cfg.n_angle(), cfg.n_s(shape)
    pieces = tool_pieces(shape)
    zmax = shape.total_length_mm
    rmax = max(shape.radius_mm, shape.shank_radius_mm)
    eps = cfg.offset_mm(grid.voxel_mm)
    lever = shape.s_max
    maps = np.zeros((max(1, min(chunk, len(steps))), na, ns), dtype=np.bool_)
    n = len(steps)
    raw = np.zeros((n, EK.N_STATS))
    for first in range(0, n, maps.shape[0]):
        stop = min(n, first + maps.shape[0])
        s = first
        while True:
            st, s = EK.run_steps(*grid.arrays, grid.dims, grid.origin_mm, grid.voxel_mm, pieces,
                                 zmax, rmax, steps.c0, steps.c1, steps.axis0, steps.axis1,
                                 steps.x_ref, steps.velocity_mm_s, steps.omega_rad_s, s, stop,
                                 remove, pr.prof, pr.zedge, pr.cphi, pr.sphi, pr.cedge,
                                 pr.sedge, eps, lever, pr.j_lat, maps, first, raw)
            if st == VK.ST_OK:
                break
            grid._grow(st)
        grid.removed_voxels += int(raw[first:stop, EK.S_REMOVED].sum())
        yield EngagementChunk(first, maps[: stop - first],
                              EngagementStats.from_raw(raw[first:stop], grid.voxel_mm,
                                                       steps.dt_s[first:stop]))


@dataclass(frozen=True)
class EngagementMap:
    material: np.ndarray
    angle_step_rad: float
    s_step_mm: float
    frame: np.ndarray
    ap_mm: float
    ae_mm: float
    arc_start_rad: float
    arc_end_rad: float

    @property
    def cells(self) -> int:
        return int(self.material.sum())


def engagement_map(grid: VoxelGrid, shape: ToolShape, tip_mm, axis, x_ref=None,
                   velocity_mm_s=(0.0, 0.0, 0.0), omega_rad_s=(0.0, 0.0, 0.0),
                   cfg: EngagementConfig = EngagementConfig()) -> EngagementMap:
    """The map of one pose, without removing anything (see the module docstring)."""
    tip = np.asarray(tip_mm, dtype=np.float64).reshape(1, 3)
    ax = np.asarray(axis, dtype=np.float64).reshape(1, 3)
    ax = ax / np.linalg.norm(ax)
    xr = default_x_ref(ax) if x_ref is None else np.asarray(x_ref, float).reshape(1, 3)
    F = tool_frame(ax[0], xr[0])
    st = Steps(tip, tip, ax, ax, np.ascontiguousarray(xr),
               np.asarray(velocity_mm_s, float).reshape(1, 3),
               np.asarray(omega_rad_s, float).reshape(1, 3), np.zeros(1),
               np.zeros(1, np.int64), np.ones(1, bool), np.zeros(1, np.int64))
    (ch,) = list(run_steps(grid, shape, st, cfg, chunk=1, remove=False))
    s = ch.stats
    return EngagementMap(ch.material[0].copy(), cfg.angle_step_rad, cfg.s_step_mm, F,
                         float(s.ap_mm[0]), float(s.ae_mm[0]), float(s.arc_start_rad[0]),
                         float(s.arc_end_rad[0]))


@dataclass(frozen=True)
class MachiningResult:
    steps: Steps
    stats: EngagementStats
    engaged_fraction: np.ndarray = field(default=None)  # cells / map size per step


def machine_toolpath(grid: VoxelGrid, toolpath: Toolpath, shapes: Sequence[ToolShape],
                     cfg: EngagementConfig = EngagementConfig(), *, chunk: int = 256,
                     on_chunk=None) -> MachiningResult:
    """Cut the whole toolpath out of ``grid`` (rapids too: they remove what they cross),
    computing every step's engagement map. ``shapes[i]`` is the envelope of
    ``toolpath.tools[i]``; ``on_chunk(shape, steps, chunk)`` receives the maps as they are
    made (the force model's hook; ``chunk.first`` indexes those ``steps``, the tool's
    stretch of the toolpath); only the statistics are kept. Moves with no tool loaded
    (tool_index -1 in a toolpath that declares tools) remove nothing and have empty stats; a
    toolpath without tools uses ``shapes[0]`` throughout."""
    if not shapes:
        raise ValueError("no tool shapes")
    if toolpath.tools and len(shapes) != len(toolpath.tools):
        raise ValueError(f"{len(shapes)} tool shapes for {len(toolpath.tools)} tools")
    step = cfg.step_mm(grid.voxel_mm)
    steps = plan_steps(toolpath, step, [s.flute_length_mm for s in shapes], cfg.rapid_mm_min)
    n = len(steps)
    raw_parts = []
    ti = steps.tool_index.copy()
    if not toolpath.tools:
        ti[:] = 0
    bounds = np.flatnonzero(np.diff(ti)) + 1
    starts = np.concatenate([[0], bounds]).astype(int)
    ends = np.concatenate([bounds, [n]]).astype(int)
    for a, b in zip(starts, ends):
        if b <= a:
            continue
        if ti[a] < 0:
            m = b - a
            nan = np.full(m, np.nan)
            raw_parts.append((a, EngagementStats(np.zeros(m), nan, np.zeros(m, np.int64),
                                                 np.zeros(m), nan, nan, nan), 1))
            continue
        shape = shapes[int(ti[a])]
        sub = steps.select(slice(a, b))
        for ch in run_steps(grid, shape, sub, cfg, chunk=chunk):
            raw_parts.append((a + ch.first, ch.stats, ch.material.shape[1] * ch.material.shape[2]))
            if on_chunk is not None:
                on_chunk(shape, sub, ch)
    if raw_parts:
        st = EngagementStats(*(np.concatenate([getattr(p[1], f) for p in raw_parts])
                               for f in EngagementStats.__dataclass_fields__))
        frac = np.concatenate([p[1].cells / p[2] for p in raw_parts])
    else:
        z = np.zeros(0)
        st = EngagementStats(z, z, z.astype(np.int64), z, z, z, z)
        frac = z
    return MachiningResult(steps, st, frac)
