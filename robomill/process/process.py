"""The process forces along a toolpath: the shared function that placement, design and
simulate call, and the pieces they share (cutters, force models, the designed speeds).

:func:`mean_wrenches_along_path` machines the stock (the voxel model advanced along the
whole path, rapids included, at the volume step of :mod:`robomill.stock.engagement`) and, at each
requested sample pose, evaluates the force model (eqs. 8 to 10) over one spindle revolution
with the engagement map of the volume step that ends nearest to the sample (the map is held
over that revolution; the tool moves at its feed, no vibration). It returns the mean force
and the mean moment about the TCP (the tool tip) over that revolution, in workpiece axes,
and the engagement figures of that step.

Conventions: workpiece frame and axes (the APT program's), mm, N, N*mm, s, rad. The
wrench is the load that the workpiece exerts on the tool. Angles of the engaged arc
(``entry_rad``, ``exit_rad``) are in the tool frame of :func:`robomill.stock.engagement.tool_frame`
(from its +x, counterclockwise about the tool axis), with the ``x_ref`` reported per sample.

The moment about the tip, ``sum r_i x dF_i``, is evaluated with the force kernel itself:
its per-segment table with the columns t, d, n replaced by r x t, r x d, r x n (both vectors
turn with the spindle, so their cross product does too), see :func:`moment_table`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from robomill.cutting import (C_D, C_N, C_T, CutterSpec, CuttingCoefficients, ForceModel,
    ToolLibrary, get_material, resolve_cutter, segment_forces_kernel)
from robomill.errors import InputError
from robomill.sampling import PathSamples
from robomill.stock import (DEFAULT_VOXEL_MM, EngagementConfig, Steps, VoxelGrid, default_x_ref,
    entry_exit, plan_steps, run_steps, tool_frame)
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START, Toolpath

MRR_WINDOW_MM = 1.0
"""Path length over which the removed volume is averaged for the MRR at a sample."""


# ----------------------------------------------------------------------------------------
# shared preparation
# ----------------------------------------------------------------------------------------

def apply_design(toolpath: Toolpath, *, spindle_rpm: float | None = None,
                 feed_mm_min: float | None = None) -> Toolpath:
    """The toolpath at the designed spindle speed with each feed move's own feed per tooth
    kept: a move programmed at feed f and speed n runs at f * n_design / n, so ramps and
    finishing moves keep their relation to the main cut. ``feed_mm_min`` (the design's main
    feed) is used only for feed moves programmed with the spindle off, and as the feed of
    every feed move when no ``spindle_rpm`` is given. None keeps the program's values.
    Rapids keep their NaN feed; the speed is set on every point where the spindle is on."""
    if spindle_rpm is None and feed_mm_min is None:
        return toolpath
    rpm = toolpath.spindle_rpm.copy()
    feed = toolpath.feed_mm_min.copy()
    is_feed = toolpath.kind == KIND_FEED
    if feed_mm_min is not None and not (feed_mm_min > 0 and math.isfinite(feed_mm_min)):
        raise InputError(f"designed feed {feed_mm_min} mm/min must be > 0")
    if spindle_rpm is not None:
        if not (spindle_rpm > 0 and math.isfinite(spindle_rpm)):
            raise InputError(f"designed spindle speed {spindle_rpm} 1/min must be > 0")
        on = toolpath.spindle_dir != 0
        scale = np.where(toolpath.spindle_rpm > 0,
                         float(spindle_rpm) / np.where(toolpath.spindle_rpm > 0,
                                                       toolpath.spindle_rpm, 1.0), np.nan)
        rpm[on] = float(spindle_rpm)
        scaled = is_feed & np.isfinite(scale)
        feed[scaled] = toolpath.feed_mm_min[scaled] * scale[scaled]
        if feed_mm_min is not None:
            feed[is_feed & ~np.isfinite(scale)] = float(feed_mm_min)
    else:
        feed[is_feed] = float(feed_mm_min)
    return dataclasses.replace(toolpath, spindle_rpm=rpm, feed_mm_min=feed)


@dataclass(frozen=True)
class Cutters:
    """The toolpath's tools as the force model needs them, index = ``Toolpath.tool_index``."""

    specs: tuple[CutterSpec, ...]
    warnings: tuple[str, ...]

    @property
    def shapes(self):
        return tuple(s.shape() for s in self.specs)


def resolve_cutters(toolpath: Toolpath, library: ToolLibrary | None = None) -> Cutters:
    """Resolve every tool of the program (:func:`robomill.cutting.tools.resolve_cutter`); a program
    without a cutter is bad input."""
    if not toolpath.tools:
        raise InputError("the program declares no cutter (CUTTER): the process forces need "
                         "the tool's geometry", file=toolpath.source)
    specs, warns = [], []
    for t in toolpath.tools:
        s, w = resolve_cutter(t, library)
        specs.append(s)
        warns.extend(w)
    return Cutters(tuple(specs), tuple(warns))


def coefficients_for(toolpath: Toolpath, material: str | CuttingCoefficients | None = None,
                     user_file: str | Path | None = None) -> CuttingCoefficients:
    """The cutting coefficients: given ones, the named material, the program's
    ``$$ robomill material`` or the default (EN AW-2007)."""
    if isinstance(material, CuttingCoefficients):
        return material
    return get_material(material if material is not None else toolpath.material,
                        user_file).coefficients


def stock_grid(toolpath: Toolpath, voxel_mm: float = DEFAULT_VOXEL_MM,
               base_dir: str | Path | None = None) -> VoxelGrid:
    """The voxel stock of the program's ``$$ robomill stock`` annotations."""
    if toolpath.stock is None or not toolpath.stock.solids:
        raise InputError("the program declares no stock ($$ robomill stock box ... or stl "
                         "...): the process forces need the material", file=toolpath.source)
    if base_dir is None and toolpath.source:
        base_dir = Path(toolpath.source).parent
    return VoxelGrid.from_stock(toolpath.stock, base_dir, voxel_mm)


def moment_table(model: ForceModel) -> np.ndarray:
    """The force kernel's packed segment table with the force directions t, d, n replaced
    by r x t, r x d, r x n (r = the segment's midpoint): the kernel then sums the moment
    about the tool tip (tool axes) instead of the force."""
    seg = model._seg.copy()  # noqa: SLF001 - same package, layout of _force_kernels
    sg = model.segments
    seg[:, C_T:C_T + 3] = np.cross(sg.r, sg.t)
    seg[:, C_D:C_D + 3] = np.cross(sg.r, sg.d)
    seg[:, C_N:C_N + 3] = np.cross(sg.r, sg.n)
    return np.ascontiguousarray(seg)


def step_path_s(toolpath: Toolpath, steps) -> np.ndarray:
    """Path length (as :meth:`Toolpath.path_s_mm`) at the end of every volume step."""
    s_end = toolpath.path_s_mm()
    seg = toolpath.segment_lengths_mm()
    out = np.empty(len(steps))
    if len(steps) == 0:
        return out
    mv = steps.move
    first = np.r_[True, mv[1:] != mv[:-1]]
    starts = np.flatnonzero(first)
    counts = np.diff(np.r_[starts, len(mv)])
    k = np.arange(len(mv)) - np.repeat(starts, counts) + 1
    m = np.repeat(counts, counts)
    out[:] = s_end[mv - 1] + seg[mv] * k / m
    return out


def steps_at_samples(toolpath: Toolpath, samples: PathSamples, rotation_step_mm: float,
                     lever_mm: float | Sequence[float], rapid_mm_min: float = 30000.0
                     ) -> tuple[Steps, np.ndarray, np.ndarray]:
    """Volume steps that end at the samples: every move is cut at the samples that lie on it
    and, where it turns the tool axis, also into ``ceil(dtheta * lever / rotation_step_mm)``
    equal parts (as :func:`robomill.stock.engagement.plan_steps` bounds the rotation of a
    step). A step that only translates is swept exactly whatever its length, so the stock
    at a step's end is the stock that :func:`plan_steps`' finer steps leave there (up to the
    voxels on the envelope's surface), and one engagement map per sample is taken instead
    of one per half voxel of path. Velocities and angular velocities are the move's, as in
    ``plan_steps``.

    Returns the steps, the path length at the end of each step, and for each sample the
    step that ends at it (-1 where the sample's move has no step: the start point, a move
    that neither translates nor turns)."""
    if not rotation_step_mm > 0:
        raise ValueError("rotation step must be > 0")
    P, A = toolpath.position_mm, toolpath.tool_axis
    n = len(toolpath)
    seg = toolpath.segment_lengths_mm()
    s_end = toolpath.path_s_mm()
    lever = np.broadcast_to(np.asarray(lever_mm, dtype=np.float64),
                            (max(len(toolpath.tools), 1),))
    smove = np.asarray(samples.move, dtype=np.int64)
    order = np.argsort(smove, kind="stable")
    lo = np.searchsorted(smove[order], np.arange(n), side="left")
    hi = np.searchsorted(smove[order], np.arange(n), side="right")
    pick = np.full(len(samples), -1, dtype=np.int64)
    rows: dict[str, list] = {f: [] for f in ("c0", "c1", "axis0", "axis1", "velocity_mm_s",
                                              "omega_rad_s", "dt_s", "move", "feed",
                                              "tool_index", "s")}
    count = 0
    for i in range(1, n):
        if toolpath.kind[i] == KIND_START:
            continue
        p0, p1 = P[i - 1], P[i]
        a0, a1 = A[i - 1] / np.linalg.norm(A[i - 1]), A[i] / np.linalg.norm(A[i])
        ti = int(toolpath.tool_index[i])
        lev = float(lever[ti]) if ti >= 0 else float(lever[0])
        L = float(seg[i])
        th = float(math.acos(min(1.0, max(-1.0, float(np.dot(a0, a1))))))
        disp = max(L, th * lev)
        if disp <= 1e-12:
            continue
        here = order[lo[i]:hi[i]]
        if L > 0:
            t_s = np.clip((np.asarray(samples.s_mm)[here] - (s_end[i] - L)) / L, 0.0, 1.0)
        else:
            t_s = np.ones(len(here))
        m_rot = max(1, int(math.ceil(th * lev / rotation_step_mm - 1e-9))) if th > 1e-12 else 1
        t = np.unique(np.r_[np.arange(1, m_rot + 1) / m_rot, t_s])
        t = t[t > 1e-12]
        if len(t) == 0 or t[-1] < 1.0:
            t = np.r_[t, 1.0]
        t0 = np.r_[0.0, t[:-1]]
        m = len(t)
        pos0 = p0 + t0[:, None] * (p1 - p0)
        pos1 = p0 + t[:, None] * (p1 - p0)
        if th > 1e-12:
            sn = math.sin(th)
            slerp = lambda u: (np.sin((1 - u) * th)[:, None] * a0  # noqa: E731
                               + np.sin(u * th)[:, None] * a1) / sn
            ax0, ax1 = slerp(t0), slerp(t)
            rot = np.cross(a0, a1)
            rot = rot / np.linalg.norm(rot) if np.linalg.norm(rot) > 1e-15 else np.zeros(3)
        else:
            ax0 = ax1 = np.repeat(a0[None, :], m, axis=0)
            rot = np.zeros(3)
        rapid = toolpath.kind[i] == KIND_RAPID or not np.isfinite(toolpath.feed_mm_min[i])
        speed = (rapid_mm_min if rapid else float(toolpath.feed_mm_min[i])) / 60.0
        dur = disp / speed
        rows["c0"].append(pos0)
        rows["c1"].append(pos1)
        rows["axis0"].append(ax0)
        rows["axis1"].append(ax1)
        rows["velocity_mm_s"].append(np.repeat(((p1 - p0) / dur)[None, :], m, axis=0))
        rows["omega_rad_s"].append(np.repeat((rot * th / dur)[None, :], m, axis=0))
        rows["dt_s"].append(dur * (t - t0))
        rows["move"].append(np.full(m, i, dtype=np.int64))
        rows["feed"].append(np.full(m, not rapid))
        rows["tool_index"].append(np.full(m, ti, dtype=np.int64))
        rows["s"].append(s_end[i] - L + L * t)
        if len(here):
            pick[here] = count + np.minimum(np.searchsorted(t, t_s - 1e-12, side="left"),
                                            m - 1)
        count += m
    if not rows["c0"]:
        e3 = np.zeros((0, 3))
        return (Steps(e3, e3, e3, e3, e3, e3, e3, np.zeros(0), np.zeros(0, np.int64),
                      np.zeros(0, bool), np.zeros(0, np.int64)), np.zeros(0), pick)
    out = {f: np.ascontiguousarray(np.concatenate(rows[f])) for f in rows}
    s_step = out.pop("s")
    out["x_ref"] = np.ascontiguousarray(default_x_ref(out["axis1"]))
    return Steps(**out), s_step, pick


def nearest_steps(step_s: np.ndarray, step_move: np.ndarray, samples: PathSamples
                  ) -> np.ndarray:
    """For each sample, the volume step of its move whose end is nearest in path length
    (-1 where the sample's move has no step, e.g. the start point)."""
    out = np.full(len(samples), -1, dtype=np.int64)
    if len(step_s) == 0:
        return out
    mv = np.asarray(samples.move, dtype=np.int64)
    lo = np.searchsorted(step_move, mv, side="left")
    hi = np.searchsorted(step_move, mv, side="right")
    for i in range(len(mv)):
        a, b = lo[i], hi[i]
        if b <= a:
            continue
        j = a + int(np.searchsorted(step_s[a:b], samples.s_mm[i] - 1e-9, side="left"))
        j = min(j, b - 1)
        if j > a and abs(step_s[j - 1] - samples.s_mm[i]) < abs(step_s[j] - samples.s_mm[i]):
            j -= 1
        out[i] = j
    return out


REMOVE_ROWS = 4096
"""Volume steps per call of the removal kernel in :func:`remove_steps`."""


def remove_steps(grid: VoxelGrid, shape, steps, progress: Callable | None = None,
                 rows: int | None = None) -> np.ndarray:
    """Remove the sweeps of ``steps`` (one tool, ``shape``; steps whose ``tool_index`` is
    negative, no tool loaded, remove nothing) from ``grid`` in order: the removal of
    :func:`robomill.stock.machine_toolpath` (the same kernel, the same sweeps in the same
    order, so the same voxels) without the engagement maps it also computes. Returns the
    volume each step removed (mm^3, as machine_toolpath's ``stats.removed_mm3``);
    ``progress(done, total)`` in volume steps."""
    n = len(steps)
    out = np.zeros(n)
    block = REMOVE_ROWS if rows is None else int(rows)
    on = np.asarray(steps.tool_index) >= 0
    for a in range(0, n, block):
        b = min(n, a + block)
        sel = np.flatnonzero(on[a:b]) + a
        if len(sel):
            cnt = grid.remove_sweeps(shape, steps.c0[sel], steps.c1[sel], steps.axis0[sel],
                                     steps.axis1[sel])
            out[sel] = cnt * grid.voxel_mm ** 3
        if progress is not None:
            progress(b, n)
    return out


def window_mrr(step_s: np.ndarray, removed_mm3: np.ndarray, dt_s: np.ndarray,
               s_mm: np.ndarray, window_mm: float = MRR_WINDOW_MM) -> np.ndarray:
    """Removed volume of the steps ending within +-window/2 of each s, over their time."""
    cv = np.r_[0.0, np.cumsum(removed_mm3)]
    ct = np.r_[0.0, np.cumsum(dt_s)]
    a = np.searchsorted(step_s, np.asarray(s_mm) - 0.5 * window_mm, side="left")
    b = np.searchsorted(step_s, np.asarray(s_mm) + 0.5 * window_mm, side="right")
    t = ct[b] - ct[a]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(t > 0, (cv[b] - cv[a]) / t, 0.0)


# ----------------------------------------------------------------------------------------
# the shared function
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MeanWrenches:
    """Process figures at the sample poses (arrays over the P samples). Forces and moments
    are the means over one spindle revolution, workpiece axes, on the tool, the moment about
    the tool tip. Where a sample does not cut (start point, rapid, spindle off, no material)
    the force is 0 and ``cutting`` is False.

    ``entry_rad``/``exit_rad`` are NaN where nothing is engaged, ``ae_mm`` NaN without a
    lateral feed. ``step`` is the volume step whose map was used (-1: none)."""

    force_N: np.ndarray          # (P, 3)
    moment_Nmm: np.ndarray       # (P, 3)
    ap_mm: np.ndarray            # (P,)
    ae_mm: np.ndarray            # (P,)
    entry_rad: np.ndarray        # (P,)
    exit_rad: np.ndarray         # (P,)
    mrr_mm3_s: np.ndarray        # (P,)
    cutting: np.ndarray          # (P,) bool
    x_ref: np.ndarray            # (P, 3) tool frame reference of the angles
    step: np.ndarray             # (P,) int64
    removed_volume_mm3: float    # removed by the whole path
    rapid_removed_mm3: float     # of which by rapid moves (a collision with the stock)
    warnings: tuple[str, ...]

    @property
    def wrench(self) -> np.ndarray:
        """(P, 6): force and moment, workpiece axes at the TCP."""
        return np.hstack([self.force_N, self.moment_Nmm])


def mean_wrenches_along_path(toolpath: Toolpath, samples: PathSamples, *,
                             voxel_mm: float = DEFAULT_VOXEL_MM,
                             material: str | CuttingCoefficients | None = None,
                             cutters: Cutters | None = None,
                             steps_per_rev: int = 360,
                             spindle_rpm: float | None = None,
                             feed_mm_min: float | None = None,
                             engagement_config: EngagementConfig | None = None,
                             grid: VoxelGrid | None = None,
                             base_dir: str | Path | None = None,
                             engagement: str = "length",
                             stepping: str = "volume",
                             progress: "Callable[[int, int], None] | None" = None
                             ) -> MeanWrenches:
    """Mean process wrench and engagement at the sample poses (see the module docstring).

    toolpath          the program (workpiece frame); its stock, tools and material are used
    samples           poses along it, from :func:`robomill.sampling.sample_path` of the
                      same toolpath (any step: placement uses 10 mm, simulate 0.3 mm)
    voxel_mm          voxel edge of the stock (0.1 mm, the paper's)
    material          a material name, coefficients, or None (the program's / default)
    cutters           resolved tools (default: :func:`resolve_cutters` of the program)
    steps_per_rev     time steps of the force model per revolution (360)
    spindle_rpm, feed_mm_min   designed speed and feed for the feed moves (None: program's)
    engagement_config map and volume-step resolution (default: 1 deg x 0.1 mm, h/2)
    grid              a stock to machine instead of the program's (it is modified)
    base_dir          folder against which an STL stock path is resolved
    stepping          "volume": the volume steps of :func:`plan_steps` (half a voxel; a map
                      per step, the one ending nearest to each sample is used: simulate's
                      stepping); "samples": :func:`steps_at_samples` (steps end at the
                      samples, a map per sample: the cost grows with the number of samples
                      and moves, not with the path length over the voxel edge)
    progress          called with (steps done, steps) as the stock is machined

    The stock is cut along the whole path (the grid ends machined). Deterministic.
    """
    if stepping not in ("volume", "samples"):
        raise ValueError(f"stepping {stepping!r}: 'volume' or 'samples'")
    tp = apply_design(toolpath, spindle_rpm=spindle_rpm, feed_mm_min=feed_mm_min)
    cut = resolve_cutters(tp) if cutters is None else cutters
    coeffs = coefficients_for(tp, material)
    cfg = EngagementConfig() if engagement_config is None else engagement_config
    g = stock_grid(tp, voxel_mm, base_dir) if grid is None else grid
    shapes = cut.shapes
    levers = [s.flute_length_mm for s in shapes]
    if stepping == "volume":
        steps = plan_steps(tp, cfg.step_mm(g.voxel_mm), levers, cfg.rapid_mm_min)
        s_step = step_path_s(tp, steps)
        pick = nearest_steps(s_step, steps.move, samples)
    else:
        steps, s_step, pick = steps_at_samples(tp, samples, cfg.step_mm(g.voxel_mm), levers,
                                               cfg.rapid_mm_min)
    n_steps = len(steps)
    P = len(samples)
    force = np.zeros((P, 3))
    moment = np.zeros((P, 3))
    ap = np.zeros(P)
    ae = np.full(P, np.nan)
    entry = np.full(P, np.nan)
    exit_ = np.full(P, np.nan)
    cutting = np.zeros(P, dtype=bool)
    xref = np.zeros((P, 3))
    removed = np.zeros(n_steps)
    by_step: dict[int, list[int]] = {}
    for i, j in enumerate(pick):
        if j >= 0:
            by_step.setdefault(int(j), []).append(i)
    used = np.zeros(n_steps, dtype=bool)  # the steps whose maps give a sample's forces
    used[list(by_step)] = True
    models: dict[int, tuple[ForceModel, np.ndarray]] = {}
    ti_all = np.where(steps.tool_index < 0, 0, steps.tool_index)
    bounds = np.flatnonzero(np.diff(ti_all)) + 1
    starts = np.r_[0, bounds].astype(int)
    ends = np.r_[bounds, n_steps].astype(int)
    warnings = list(cut.warnings)
    spindle_dir_step = tp.spindle_dir[steps.move] if n_steps else np.zeros(0, np.int8)
    rpm_step = tp.spindle_rpm[steps.move] if n_steps else np.zeros(0)
    for a, b in zip(starts, ends):
        if b <= a:
            continue
        ti = int(ti_all[a])
        if ti not in models:
            fm = ForceModel(cut.specs[ti].segments(), coeffs, steps_per_rev=steps_per_rev,
                            ds_mm=cfg.s_step_mm, engagement=engagement)
            models[ti] = (fm, moment_table(fm))
        fm, mseg = models[ti]
        block = fm.new_block()
        mblock = fm.new_block()
        for k0, ch in _maps_where_used(g, shapes[ti], steps, a, b, used, cfg, removed,
                                       progress):
            nk = ch.material.shape[0]
            for kk in range(nk):
                k = k0 + kk
                if k not in by_step:
                    continue
                idx = by_step[k]
                F = tool_frame(steps.axis1[k], steps.x_ref[k])
                st = ch.stats
                xref[idx] = steps.x_ref[k]
                if st.cells[kk] == 0 or not steps.feed[k] or rpm_step[k] <= 0:
                    ap[idx] = st.ap_mm[kk] if st.cells[kk] else 0.0
                    continue
                if spindle_dir_step[k] < 0:
                    raise InputError("counterclockwise spindle (SPINDL/...,CCLW, M04) is not "
                                     "supported by the force model (right-hand cut, M03)",
                                     file=tp.source, line=int(tp.line[steps.move[k]]))
                m = ch.material[kk]
                n_rev_s = float(rpm_step[k]) / 60.0
                v = F.T @ steps.velocity_mm_s[k]
                w = F.T @ steps.omega_rad_s[k]
                fm.evaluate(m, block, v_trans_mm_s=v, n_rev_s=n_rev_s, v_rot_rad_s=w)
                _evaluate_table(fm, mseg, m, mblock, v, w, n_rev_s)
                force[idx] = F @ block.force_N.mean(axis=0)
                moment[idx] = F @ mblock.force_N.mean(axis=0)
                cutting[idx] = True
                ap[idx] = st.ap_mm[kk]
                ae[idx] = st.ae_mm[kk]
                en, ex = entry_exit(st.arc_start_rad[kk], st.arc_end_rad[kk],
                                    int(spindle_dir_step[k]))
                entry[idx] = en
                exit_[idx] = ex
    mrr = window_mrr(s_step, removed, steps.dt_s, samples.s_mm) if n_steps else np.zeros(P)
    mrr = np.where(np.isin(samples.kind, [KIND_FEED]), mrr, 0.0)
    rapid_removed = float(removed[~steps.feed].sum()) if n_steps else 0.0
    if rapid_removed > 0:
        warnings.append(f"rapid moves remove {rapid_removed:.3f} mm^3 of stock (the tool "
                        "crosses material at rapid speed)")
    return MeanWrenches(force, moment, ap, ae, entry, exit_, mrr, cutting, xref, pick,
                        float(removed.sum()), rapid_removed, tuple(warnings))


MAPLESS_ROWS = 4096
"""Volume steps per removal call between the steps whose maps are used
(:func:`_maps_where_used`)."""


def _maps_where_used(g: VoxelGrid, shape, steps: Steps, a: int, b: int, used: np.ndarray,
                     cfg: EngagementConfig, removed: np.ndarray,
                     progress: Callable | None):
    """``run_steps`` over ``steps[a:b]`` with the engagement maps (and their statistics)
    of the ``used`` steps only, as (index of the chunk's first step, chunk): the steps in
    between are removed without maps (``VoxelGrid.remove_sweeps``, the removal of
    run_steps: the same sweeps in the same order, so the same voxels before every map).
    Placement's samples use one step in ~100 on a 5-axis job, whose maps were half of the
    cost. ``removed`` (mm^3 per step) is filled for every step."""
    vol = g.voxel_mm ** 3
    n_total = len(used)
    idx = np.flatnonzero(used[a:b]) + a
    # runs of consecutive used steps: [lo, hi)
    cuts = np.flatnonzero(np.diff(idx) > 1) + 1 if len(idx) else np.zeros(0, int)
    runs = [(int(r[0]), int(r[-1]) + 1) for r in np.split(idx, cuts)] if len(idx) else []
    pos = a
    for lo, hi in runs + [(b, b)]:
        for c in range(pos, lo, MAPLESS_ROWS):  # the steps before the run: no maps
            d = min(lo, c + MAPLESS_ROWS)
            cnt = g.remove_sweeps(shape, steps.c0[c:d], steps.c1[c:d], steps.axis0[c:d],
                                  steps.axis1[c:d])
            removed[c:d] = cnt * vol
            if progress is not None:
                progress(d, n_total)
        if hi > lo:
            for ch in run_steps(g, shape, steps.select(slice(lo, hi)), cfg):
                k0 = lo + ch.first
                nk = ch.material.shape[0]
                removed[k0:k0 + nk] = ch.stats.removed_mm3
                if progress is not None:
                    progress(k0 + nk, n_total)
                yield k0, ch
        pos = hi


def _evaluate_table(fm: ForceModel, seg: np.ndarray, material: np.ndarray, out, v, w,
                    n_rev_s: float, phi0: float = 0.0) -> float:
    """The force kernel on another packed table (e.g. :func:`moment_table`), the map and
    velocities as in :meth:`ForceModel.evaluate` (v, w (3,) tool axes)."""
    m = np.ascontiguousarray(material, dtype=np.bool_)
    return float(segment_forces_kernel(
        seg, fm._s_bins(m.shape[1]), fm._flute, m, m.any(axis=0),  # noqa: SLF001
        np.ascontiguousarray(np.reshape(v, (1, 3)), dtype=np.float64),
        np.ascontiguousarray(np.reshape(w, (1, 3)), dtype=np.float64),
        1.0 / (n_rev_s * fm.n_flutes), float(phi0), 2.0 * math.pi / fm.steps_per_rev,
        fm._coeffs, fm.h_min_mm, fm.ds_mm, fm._mode,  # noqa: SLF001
        out.force_N, out.torque_Nmm, out.flute_force_N, out.spindle_angle_rad))


__all__: Sequence[str] = ("MeanWrenches", "mean_wrenches_along_path", "apply_design",
                          "resolve_cutters", "Cutters", "coefficients_for", "stock_grid",
                          "moment_table", "step_path_s", "nearest_steps", "steps_at_samples",
                          "window_mrr", "MRR_WINDOW_MM")
