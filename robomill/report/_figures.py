"""The figures of the run report (``robomill.report``): each a function from plain arrays to
PNG bytes.

Figures are drawn with matplotlib's object API (``Figure`` with the Agg canvas, no pyplot
state), so drawing is independent of the caller's backend and of other figures. The PNGs
carry no ``Software`` metadata, so the same data gives the same bytes.
Units: mm, N, s, deg on the axes (every axis label says which).

Layout: fixed margins in inches (:func:`margin_figure`) rather than matplotlib's
constrained layout, which measured every tick label of every axes twice per figure and was
about half of the report's drawing time (issue 15). The margins hold the widest tick labels
these figures draw (up to 7 characters at 10 pt, 0.85 in with the axis label); legends
outside the axes are measured (:func:`legend_below`, :func:`legends_right`) and the axes
moved to make room for them.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

# Box edges as pairs of corner indices; corner k has bit 0 -> x, bit 1 -> y, bit 2 -> z.
_BOX_EDGES = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
              (0, 4), (1, 5), (2, 6), (3, 7))
_KIND_RAPID = 1
_KIND_FEED = 2
_AXES = "xyz"


def margin_figure(width_in: float, height_in: float, *, left: float = 0.85,
                  right: float = 0.2, bottom: float = 0.6, top: float = 0.35,
                  wspace: float = 0.2, hspace: float = 0.2, dpi: float = 100):
    """A figure on the Agg canvas whose subplots keep fixed margins: ``left`` .. ``top`` in
    inches from the figure's edges (the defaults hold 10 pt tick labels of up to 7
    characters plus the axis label on the left, tick labels and the x label below, a title
    above); ``wspace``, ``hspace`` as matplotlib's (fractions of the mean axes width and
    height)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=left / width_in, right=1.0 - right / width_in,
                        bottom=bottom / height_in, top=1.0 - top / height_in,
                        wspace=wspace, hspace=hspace)
    return fig


_figure = margin_figure


def _legend_inches(fig, legend) -> tuple[float, float]:
    """Width and height (in) of a legend as it will be drawn (its text measured only)."""
    bb = legend.get_window_extent(fig.canvas.get_renderer())
    return bb.width / fig.dpi, bb.height / fig.dpi


def legend_below(fig, *, ncol: int, fontsize: float, bottom: float = 0.6,
                 gap: float = 0.05, handles: list | None = None) -> None:
    """The figure's legend (``handles``, or the labelled artists of every axes) centred
    along the bottom edge, the subplots raised so that ``bottom`` inches (tick labels, x
    label) stay free above it."""
    extra = {} if handles is None else {"handles": handles}
    leg = fig.legend(loc="lower center", bbox_to_anchor=(0.5, gap / fig.get_figheight()),
                     ncol=ncol, fontsize=fontsize, **extra)
    _, h = _legend_inches(fig, leg)
    fig.subplots_adjust(bottom=(gap + h + bottom) / fig.get_figheight())


def legends_right(fig, legends, *, pad: float = 0.15) -> None:
    """Make room on the right for legends placed just outside their axes (anchored at
    x = 1.01 of the axes): the subplots' right edge moves left by the widest one."""
    w = max(_legend_inches(fig, leg)[0] for leg in legends)
    fig.subplots_adjust(right=1.0 - (w + pad + 0.01 * fig.get_figwidth()) / fig.get_figwidth())


PNG_COMPRESS_LEVEL = 3
"""zlib level of the PNGs: half the encoding time of PIL's default 6 for about 9 % more
bytes (measured on the report's figures, docs/performance.md)."""


def png_bytes(fig) -> bytes:
    """The figure as PNG bytes, without the ``Software`` metadata (deterministic). Titles
    set with ``y=1.0`` (as every figure here does) skip matplotlib's search for the top
    tick labels when drawing."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None},
                pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buf.getvalue()


_png = png_bytes


def box_corners(lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box; corner k takes hi on axis j when bit j
    of k is set."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    return np.array([[hi[j] if (k >> j) & 1 else lo[j] for j in range(3)] for k in range(8)])


def transform_points(a_T_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """``p_a = a_T_b @ p_b`` for an (n, 3) array of points."""
    p = np.asarray(p_b, dtype=np.float64).reshape(-1, 3)
    return p @ a_T_b[:3, :3].T + a_T_b[:3, 3]


def _draw_box(ax, corners: np.ndarray, i: int, j: int, **kw) -> None:
    """A box (its 8 corners in any frame) projected onto the plane of axes i, j: the
    filled convex outline plus its edges."""
    from matplotlib.patches import Polygon
    p = corners[:, [i, j]]
    hull = _convex_hull_2d(p)
    face = kw.pop("facecolor", "none")
    alpha = kw.pop("alpha", 1.0)
    label = kw.pop("label", None)
    filled = face != "none"
    ax.add_patch(Polygon(hull, closed=True, facecolor=face, alpha=alpha, edgecolor="none",
                         label=label if filled else None))
    if not filled:
        kw["label"] = label
    seg = np.full((3 * len(_BOX_EDGES), 2), np.nan)  # the edges as one line, NaN-separated
    for n, (a, b) in enumerate(_BOX_EDGES):
        seg[3 * n] = p[a]
        seg[3 * n + 1] = p[b]
    ax.plot(seg[:, 0], seg[:, 1], **kw)


def _convex_hull_2d(p: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain on a few points (box outlines); returns the hull in order."""
    pts = sorted({(float(x), float(y)) for x, y in p})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [start, stop) where ``mask`` is True."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _path_lines(ax, xy: np.ndarray, kind: np.ndarray, *, feed_color: str = "tab:blue",
                rapid_color: str = "0.55", label: bool = True) -> None:
    """A sampled path: feed moves solid, rapid moves dashed. A sample's kind is the kind of
    the move that ends at it, so each run of samples starts one sample earlier."""
    first = {_KIND_FEED: True, _KIND_RAPID: True}
    for k, style, color, name in ((_KIND_RAPID, "--", rapid_color, "rapid"),
                                  (_KIND_FEED, "-", feed_color, "feed")):
        for a, b in runs(kind == k):
            a0 = max(a - 1, 0)
            ax.plot(xy[a0:b, 0], xy[a0:b, 1], style, color=color,
                    lw=1.4 if k == _KIND_FEED else 0.8,
                    label=name if (label and first[k]) else None)
            first[k] = False


def toolpath_figure(tcp_mm: np.ndarray, kind: np.ndarray,
                    stock_boxes: Sequence[tuple[Sequence[float], Sequence[float]]],
                    stock_is_bbox: bool) -> bytes:
    """Toolpath and stock in the workpiece frame: top (X-Y), front (X-Z), side (Y-Z)."""
    fig = _figure(12.0, 4.6, wspace=0.3)
    axs = fig.subplots(1, 3)
    views = ((0, 1, "top view (X-Y)"), (0, 2, "front view (X-Z)"), (1, 2, "side view (Y-Z)"))
    stock_label = "stock (bounding box)" if stock_is_bbox else "stock boxes"
    for n, (ax, (i, j, title)) in enumerate(zip(axs, views)):
        for b, (lo, hi) in enumerate(stock_boxes):
            _draw_box(ax, box_corners(lo, hi), i, j, color="tab:orange", lw=0.7,
                      facecolor="tab:orange", alpha=0.12,
                      label=stock_label if (b == 0 and n == 0) else None)
        _path_lines(ax, tcp_mm[:, [i, j]], kind, label=(n == 0))
        feed = np.flatnonzero(kind == _KIND_FEED)
        if feed.size:
            s = max(feed[0] - 1, 0)
            ax.plot(*tcp_mm[s, [i, j]], "o", color="tab:green", ms=5,
                    label="first cut" if n == 0 else None)
        ax.set_xlabel(f"{_AXES[i]} (mm, workpiece)")
        ax.set_ylabel(f"{_AXES[j]} (mm, workpiece)")
        ax.set_title(title, fontsize=10, y=1.0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    legend_below(fig, ncol=4, fontsize=8)
    return _png(fig)


def _draw_capsule(ax, p0: np.ndarray, p1: np.ndarray, radius: float, i: int, j: int,
                  **kw) -> None:
    """A capsule (segment p0-p1 swept by a sphere) projected onto the plane of axes i, j:
    exactly the 2-D capsule of the projected segment with the same radius."""
    from matplotlib.patches import Polygon
    ang = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    ring = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    pts = np.vstack([ring + p0[[i, j]], ring + p1[[i, j]]])
    ax.add_patch(Polygon(_convex_hull_2d(pts), closed=True, **kw))


def robot_cell_figure(chains_world: Sequence[np.ndarray], pose_labels: Sequence[str],
                      cell: dict, stock_world: Sequence[np.ndarray],
                      path_world: np.ndarray, kind: np.ndarray,
                      capsules_world: Sequence[tuple[np.ndarray, np.ndarray, float]] = (),
                      closeup_half_mm: float = 400.0) -> bytes:
    """The robot at a few poses (the link chain: base, frames 1..8, TCP) with the table,
    the workspace box, obstacles, the placed stock and the path, in the world frame:
    top view (X-Y) and side view (X-Z) of the cell, and the same two views close up
    around the stock (``closeup_half_mm`` beyond its extent). ``capsules_world``: the
    collision envelope (segment ends in the world, radius mm) of one pose, drawn shaded."""
    import matplotlib
    fig = _figure(12.0, 11.0, wspace=0.18, hspace=0.22)
    axs = fig.subplots(2, 2)
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, max(len(chains_world), 1)))
    if stock_world:
        pts = np.vstack(stock_world)
    elif path_world.size:
        pts = path_world
    else:
        pts = np.zeros((1, 3))
    lo, hi = pts.min(axis=0) - closeup_half_mm, pts.max(axis=0) + closeup_half_mm
    views = ((0, 1, "cell, top view (X-Y)", False), (0, 2, "cell, side view (X-Z)", False),
             (0, 1, "close-up, top view (X-Y)", True), (0, 2, "close-up, side view (X-Z)", True))
    for n, (ax, (i, j, title, close)) in enumerate(zip(axs.flat, views)):
        t = cell.get("table")
        if t:
            _draw_box(ax, box_corners(t["min_mm"], t["max_mm"]), i, j, color="saddlebrown",
                      lw=0.8, facecolor="burlywood", alpha=0.35,
                      label="table" if n == 0 else None)
        w = cell.get("workspace")
        if w:
            _draw_box(ax, box_corners(w["min_mm"], w["max_mm"]), i, j, color="tab:green",
                      lw=0.8, ls=":", label="workspace box" if n == 0 else None)
        for k, o in enumerate(cell.get("obstacles") or []):
            _draw_box(ax, box_corners(o["min_mm"], o["max_mm"]), i, j, color="0.3", lw=0.8,
                      facecolor="0.5", alpha=0.25,
                      label="obstacles" if (n == 0 and k == 0) else None)
        for k, c in enumerate(stock_world):
            _draw_box(ax, c, i, j, color="tab:orange", lw=0.6, facecolor="tab:orange",
                      alpha=0.35, label="stock (placed)" if (n == 0 and k == 0) else None)
        for k, (c0, c1, r) in enumerate(capsules_world):
            _draw_capsule(ax, c0, c1, r, i, j, facecolor="tab:blue", alpha=0.12,
                          edgecolor="tab:blue", lw=0.4,
                          label="collision envelope (one pose)" if (n == 0 and k == 0) else None)
        feed = kind == _KIND_FEED
        if np.any(feed):
            ax.plot(path_world[feed, i], path_world[feed, j], ".", color="tab:red", ms=0.8,
                    label="feed moves" if n == 0 else None)
        for chain, lab, col in zip(chains_world, pose_labels, colors):
            ax.plot(chain[:, i], chain[:, j], "-o", color=col, lw=2.0, ms=3,
                    label=lab if n == 0 else None)
            ax.plot(chain[-1, i], chain[-1, j], "x", color="k", ms=6,
                    label="TCP" if (n == 0 and lab == pose_labels[0]) else None)
        ax.plot([0.0], [0.0], "ks", ms=6, label="robot base (world origin)" if n == 0 else None)
        ax.set_xlabel(f"{_AXES[i]} (mm, world)")
        ax.set_ylabel(f"{_AXES[j]} (mm, world)")
        ax.set_title(title, fontsize=10, y=1.0)
        if close:
            ax.set_xlim(lo[i], hi[i])
            ax.set_ylim(lo[j], hi[j])
            ax.set_aspect("equal", adjustable="box")
        else:
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    legend_below(fig, ncol=4, fontsize=8)
    return _png(fig)


def _num(v) -> float:
    """A JSON number (None: NaN)."""
    return float("nan") if v is None else float(v)


def placement_figure(placement: dict, cell: dict) -> bytes:
    """Without placement.png: the stock centre of each annealing start (start and result),
    the default and the chosen placement over the table and the workspace box (top view)."""
    fig = _figure(7.5, 6.0, top=0.2)
    ax = fig.subplots()
    for key, col, edge, ls, lab in (("table", "burlywood", "saddlebrown", "-", "table"),
                                    ("workspace", "none", "tab:green", ":", "workspace box")):
        b = cell.get(key)
        if b:
            _draw_box(ax, box_corners(b["min_mm"], b["max_mm"]), 0, 1, color=edge, lw=0.8,
                      ls=ls, facecolor=col, alpha=0.35, label=lab)
    for k, s in enumerate(placement.get("starts") or []):
        v0, v = s.get("v0"), s.get("v")
        if v0 and v:
            ax.annotate("", xy=(v[0], v[1]), xytext=(v0[0], v0[1]),
                        arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})
            ax.plot([v[0]], [v[1]], "o", color="tab:blue" if s.get("feasible") else "tab:red",
                    ms=5, label="annealing results" if k == 0 else None)
    d = placement.get("default") or {}
    if d.get("stock_center_world_mm"):
        c = d["stock_center_world_mm"]
        mean = _num(placement.get("default_mean_deflection_mm"))
        ax.plot([c[0]], [c[1]], "o", color="tab:orange", mec="k", ms=9,
                label=f"default ({mean:.3f} mm)")
    c = placement.get("stock_center_world_mm")
    if c:
        ax.plot([c[0]], [c[1]], "*", color="white", mec="k", ms=16,
                label=f"chosen ({_num(placement.get('mean_deflection_mm')):.3f} mm)")
    ax.set_xlabel("stock centre x (mm, world)")
    ax.set_ylabel("stock centre y (mm, world)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def lobes_figure(lobes: Sequence[dict], spindle_rpm: float, ap_max_mm: float,
                 b_cr_min_mm: float | None, programmed: Sequence[dict]) -> bytes:
    """Stability lobes (critical axial depth over spindle speed) of every feed direction
    and pose that design evaluated, with the chosen speed and depth bound and the
    programmed depths of the moves (design's stability reserve)."""
    import matplotlib
    fig = _figure(9.0, 4.8, top=0.2)
    ax = fig.subplots()
    colors = matplotlib.colormaps["tab10"].colors
    n = 0
    for lb in lobes:
        rpm = np.asarray(lb.get("rpm") or [], dtype=np.float64)
        for p in lb.get("poses") or []:
            a = np.array([np.nan if x is None else x for x in p.get("a_lim_mm") or []],
                         dtype=np.float64)
            if a.size != rpm.size or a.size == 0:
                continue
            ax.plot(rpm, a, lw=1.0, color=colors[n % len(colors)],
                    label=f"{_num(lb.get('direction_deg')):.0f} deg, a_e "
                          f"{_num(lb.get('ae_mm')):.1f} mm, line {p.get('line')}")
            n += 1
    if b_cr_min_mm is not None:
        ax.axhline(b_cr_min_mm, color="tab:red", ls="--", lw=0.9,
                   label=f"b_cr,min = {b_cr_min_mm:.2f} mm")
    ax.axvline(spindle_rpm, color="0.3", ls=":", lw=0.9)
    ax.plot([spindle_rpm], [ap_max_mm], "k*", ms=13,
            label=f"chosen: {spindle_rpm:.0f} 1/min, a_p <= {ap_max_mm:.2f} mm")
    ap = [(r.get("ap_mm"), r.get("line")) for r in programmed if r.get("ap_mm") is not None]
    if ap:
        ax.plot([spindle_rpm] * len(ap), [a for a, _ in ap], "D", color="tab:purple", ms=5,
                mfc="none", label="programmed a_p of the moves")
    ax.set_xlabel("spindle speed (1/min)")
    ax.set_ylabel("critical axial depth a_lim (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return _png(fig)


def first_engagement(time_s: np.ndarray, force_mag_N: np.ndarray, rev_s: float,
                     rel_threshold: float = 0.05) -> tuple[float, float] | None:
    """Start and end time (s) of the first engagement: the first stretch where |F| exceeds
    ``rel_threshold`` of its peak, gaps shorter than two revolutions (tooth passes) and
    jumps in the time axis (the simulation skips non-cutting moves) bridged."""
    if time_s.size == 0 or not np.any(force_mag_N > 0):
        return None
    on = np.flatnonzero(force_mag_N > rel_threshold * float(force_mag_N.max()))
    gap_s = 2.0 * rev_s
    start = stop = on[0]
    for k in on[1:]:
        if time_s[k] - time_s[stop] > gap_s:
            break
        stop = k
    return float(time_s[start]), float(time_s[stop])


def forces_figure(time_s: np.ndarray, force_N: np.ndarray, sample_time_s: np.ndarray | None,
                  force_mean_N: np.ndarray | None, window: tuple[float, float] | None,
                  zoom_s: float, revolutions: tuple | None = None) -> bytes:
    """The cutting force on the tool over time (workpiece axes) and, below it, zooms on
    the tool's entry into and exit from the first engagement. ``time_s``, ``force_N``: the
    time steps at full resolution (at least those of the zooms); ``revolutions``: (times
    (R, 2), minimum (R, 3), maximum (R, 3), peak |F| (R,)) per revolution for the top plot
    (None: the top plot draws ``force_N``)."""
    fig = _figure(12.0, 7.5)
    gs = fig.add_gridspec(2, 2, height_ratios=(1.1, 1.0), hspace=0.36, wspace=0.18)
    top = fig.add_subplot(gs[0, :])
    mag = np.linalg.norm(force_N, axis=1)
    cols = ("tab:blue", "tab:orange", "tab:green")

    def draw(ax, sel, lw):
        for k in range(3):
            ax.plot(time_s[sel], force_N[sel, k], lw=lw, color=cols[k], label=f"F{_AXES[k]}")
        ax.plot(time_s[sel], mag[sel], lw=lw, color="k", label="|F|")

    if revolutions is None:
        draw(top, slice(None), 0.3)
    else:
        rt, lo, hi, peak = revolutions
        tm = rt.mean(axis=1) if len(rt) else np.zeros(0)
        # a break in the bands where the time axis jumps (rapids: no time steps)
        gap = np.r_[False, np.diff(tm) > 3.0 * np.median(np.diff(tm))] if len(tm) > 2 else \
            np.zeros(len(tm), bool)
        seg = np.split(np.arange(len(tm)), np.flatnonzero(gap))
        for n, ix in enumerate(seg):
            for k in range(3):
                top.fill_between(tm[ix], lo[ix, k], hi[ix, k], color=cols[k], alpha=0.45,
                                 lw=0, label=f"F{_AXES[k]} (min..max per revolution)"
                                 if n == 0 else None)
            top.plot(tm[ix], peak[ix], lw=0.6, color="k",
                     label="peak |F| per revolution" if n == 0 else None)
    if force_mean_N is not None and sample_time_s is not None:
        top.plot(sample_time_s, np.linalg.norm(force_mean_N, axis=1), color="tab:red", lw=1.2,
                 label="|mean F| per sample")
    top.set_xlabel("time (s)")
    top.set_ylabel("force on the tool (N, workpiece axes)")
    top.set_title("whole program", fontsize=10, y=1.0)
    top.grid(alpha=0.3)
    leg = top.legend(fontsize=8, ncol=5, loc="upper right")
    for h in leg.get_lines():
        h.set_linewidth(2.0)
    if window is not None:
        t0, t1 = window
        for n, (a, b, title) in enumerate(((t0 - 0.15 * zoom_s, t0 + zoom_s, "tool entry"),
                                           (t1 - zoom_s, t1 + 0.15 * zoom_s, "tool exit"))):
            top.axvspan(a, b, color="0.85", zorder=0)
            ax = fig.add_subplot(gs[1, n])
            sel = (time_s >= a) & (time_s <= b)
            draw(ax, sel, 0.6)
            ax.set_xlim(a, b)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("force (N)")
            ax.set_title(f"{title} of the first engagement ({'t' if n == 0 else 't'} = "
                         f"{t0 if n == 0 else t1:.3f} s)", fontsize=10, y=1.0)
            ax.grid(alpha=0.3)
    return _png(fig)


def _shade_rapids(ax, s_mm: np.ndarray, kind: np.ndarray) -> None:
    for n, (a, b) in enumerate(runs(kind == _KIND_RAPID)):
        ax.axvspan(s_mm[max(a - 1, 0)], s_mm[b - 1], color="0.92", zorder=0,
                   label="rapid moves" if n == 0 else None)


def deflection_figure(s_mm: np.ndarray, kind: np.ndarray, deflection_mm: np.ndarray,
                      residual_s_mm: np.ndarray, residual_mm: np.ndarray,
                      residual_kind: np.ndarray) -> bytes:
    """Top: the TCP deflection before compensation along the path (components, workpiece
    axes, and magnitude). Bottom: its magnitude beside the residual after compensation, on
    a log scale (the residual is orders of magnitude smaller)."""
    fig = _figure(12.0, 7.0, hspace=0.16)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    _shade_rapids(a1, s_mm, kind)
    for k, col in enumerate(("tab:blue", "tab:orange", "tab:green")):
        a1.plot(s_mm, deflection_mm[:, k], lw=0.9, color=col, label=f"d{_AXES[k]}")
    mag = np.linalg.norm(deflection_mm, axis=1)
    a1.plot(s_mm, mag, lw=1.2, color="k", label="|d|")
    a1.set_ylabel("deflection before (mm)")
    a1.set_title("before compensation: TCP deflection, workpiece axes", fontsize=10, y=1.0)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8, ncol=5, loc="upper right")
    _shade_rapids(a2, s_mm, kind)
    floor = 1e-9
    res = np.linalg.norm(residual_mm, axis=1)
    a2.semilogy(s_mm, np.maximum(mag, floor), color="k", lw=1.0, label="|d| before")
    a2.semilogy(residual_s_mm, np.maximum(res, floor), color="tab:red", lw=1.0,
                label="|residual| after")
    a2.set_ylim(bottom=floor)
    a2.set_xlabel("path length s (mm)")
    a2.set_ylabel("TCP error (mm, log)")
    a2.set_title(f"after compensation: predicted residual (values below {floor:g} mm drawn "
                 "at the floor)", fontsize=10, y=1.0)
    a2.grid(alpha=0.3, which="both")
    a2.legend(fontsize=8, loc="lower right")
    return _png(fig)


def joints_figure(s_mm: np.ndarray, kind: np.ndarray, axes_deg: np.ndarray,
                  min_deg: np.ndarray, max_deg: np.ndarray, margin_deg: np.ndarray,
                  required_margin_deg: float | None) -> bytes:
    """Axis angles A1..A6 along the path and each axis' distance to its nearer limit."""
    import matplotlib
    fig = _figure(12.0, 7.0, hspace=0.08)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    colors = matplotlib.colormaps["tab10"].colors
    _shade_rapids(a1, s_mm, kind)
    _shade_rapids(a2, s_mm, kind)
    for k in range(axes_deg.shape[1]):
        a1.plot(s_mm, axes_deg[:, k], color=colors[k], lw=1.0,
                label=f"A{k + 1} [{min_deg[k]:.0f}, {max_deg[k]:.0f}] deg")
        a2.plot(s_mm, margin_deg[:, k], color=colors[k], lw=1.0, label=f"A{k + 1}")
    if required_margin_deg is not None:
        a2.axhline(required_margin_deg, color="tab:red", ls="--", lw=0.9,
                   label=f"required margin {required_margin_deg:g} deg")
    a1.set_ylabel("axis angle (deg)")
    a1.set_title("KUKA axis angles of the compensated program (legend: limits)", fontsize=10, y=1.0)
    a1.grid(alpha=0.3)
    leg1 = a1.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    a2.set_xlabel("path length s (mm)")
    a2.set_ylabel("margin to the nearer limit (deg)")
    lowest = float(np.min(margin_deg)) if margin_deg.size else 0.0
    a2.set_ylim(bottom=min(0.0, lowest - 1.0))
    a2.grid(alpha=0.3)
    leg2 = a2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    legends_right(fig, (leg1, leg2))
    return _png(fig)


def model_error_figure(curve: Sequence[dict]) -> bytes:
    """The compensation's gain over the size of the model error (validation.json's
    ``model_error_curve``): per cut, the median max error without and with compensation
    (left) and the median gain (right) at each level."""
    import matplotlib
    fig = _figure(9.0, 3.8, left=0.75, top=0.15, wspace=0.3)
    ax, bx = fig.subplots(1, 2)
    colors = matplotlib.colormaps["tab10"].colors
    levels = [float(r["level"]) for r in curve]
    n_cuts = len(curve[0]["cuts"]) if curve else 0
    for c in range(n_cuts):
        col = colors[c % len(colors)]
        u = [r["cuts"][c]["uncompensated_max_mm"]["median"] for r in curve]
        v = [r["cuts"][c]["compensated_max_mm"]["median"] for r in curve]
        vw = [r["cuts"][c]["compensated_max_mm"]["max"] for r in curve]
        g = [r["cuts"][c]["gain_percent"]["median"] for r in curve]
        ax.plot(levels, u, "o--", color=col, lw=1.0, label=f"cut {c + 1}, without")
        ax.plot(levels, v, "s-", color=col, lw=1.2, label=f"cut {c + 1}, with (median)")
        ax.plot(levels, vw, "v:", color=col, lw=0.8, label=f"cut {c + 1}, with (worst)")
        bx.plot(levels, g, "s-", color=col, lw=1.2, label=f"cut {c + 1}")
    ax.set_xlabel("model error (multiples of level 1)")
    ax.set_ylabel("max machining error (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    bx.axhline(0.0, color="0.4", lw=0.8)
    bx.set_xlabel("model error (multiples of level 1)")
    bx.set_ylabel("gain of the compensation (%)")
    bx.grid(alpha=0.3)
    bx.legend(fontsize=7)
    return _png(fig)
