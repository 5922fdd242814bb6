"""The run report: one self-contained HTML page of a run folder's artefacts.

:func:`build_report` reads the artefacts that ``robomill run`` (or the stages one by one)
wrote into a folder and returns the bytes of an HTML page that needs nothing else to open:
every figure is a PNG embedded as a ``data:`` URI, the CSS is inline, there is no script
and no link to the network. The same artefacts give the same bytes (the figures carry no
timestamps or software metadata; the page records no path of the machine).

Read from the folder (docs/artefacts.md): ``placement.json``, ``design.json``,
``simulation.npz`` and ``compensation.npz`` (required; each checked against the sha256 its
downstream artefact records, so a folder mixed from two runs is refused), and, when
present, ``placement.png`` (the placement objective map, embedded as it is), ``stock.png``
(the machined stock's height map), ``run.json`` and the KRL files. The APT file is not in
the folder (artefacts record no machine paths, only its sha256): given, its stock boxes are
drawn; without it the stock is the bounding box that placement.json records. The robot is
the packaged KR 240 R2500 unless a description file is given; it must be the one the
compensation recorded.

Sections: toolpath and stock; the robot and the workpiece in the cell (the link chain of
the kinematic model at a few poses along the path); placement; stability lobes; forces over
time with zooms on the first engagement's entry and exit (the paper's Fig. 5); deflection
along the path before and after compensation (Fig. 7); axis angles and limit margins; and
tables of the key figures, the compensation iterations, findings and inputs.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from robomill import __version__
from robomill.artefacts import Artefact, read_json, read_npz, sha256_bytes, sha256_file
from robomill.errors import ArtefactError, InputError

from . import _figures as figs

REQUIRED = ("placement.json", "design.json", "simulation.npz", "compensation.npz")
SECTIONS = ("summary", "toolpath", "cell", "placement", "lobes", "forces", "deflection",
            "joints", "figures", "findings", "inputs")
N_CELL_POSES = 4
# The page may load nothing from anywhere but itself: images only as data: URIs, styles only
# inline, no scripts, no connections.
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
KIND_FEED = 2


@dataclass(frozen=True)
class RunArtefacts:
    """The artefacts of one run folder, read and checked."""

    folder: Path
    placement: Artefact
    design: Artefact
    simulation: Artefact
    compensation: Artefact
    run_summary: dict | None
    simulation_summary: dict | None
    placement_png: bytes | None
    stock_png: bytes | None
    program_files: tuple[str, ...]


def _require(folder: Path, name: str) -> Path:
    p = folder / name
    if not p.is_file():
        raise InputError(f"missing artefact {name} in the run folder (run `robomill run` "
                         "or the stage that writes it)", file=str(p))
    return p


def _optional_json(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ArtefactError(f"truncated or not JSON ({e})", file=str(path)) from None
    if not isinstance(doc, dict):
        raise ArtefactError("not a JSON object", file=str(path))
    return doc


REPORT_ARRAYS = (
    frozenset(("revolution_time_s", "revolution_force_min_N", "revolution_force_max_N",
               "revolution_force_peak_N", "engagement_time_s", "engagement_force_N",
               "first_engagement_s", "path_s_mm", "tcp_ideal_mm", "deflection_mm", "kind",
               "line", "world_T_workpiece", "spindle_rpm", "sample_time_s", "force_mean_N")),
    frozenset(("path_s_mm", "residual_mm", "axes_deg", "kind", "line", "world_T_workpiece")))
"""The arrays of simulation.npz and of compensation.npz that the report draws (the others
are checked when read, then dropped)."""


def read_run(folder: str | Path, *, force: bool = False) -> RunArtefacts:
    """Read a run folder's artefacts. A missing or foreign artefact is an
    :class:`InputError`/:class:`ArtefactError` naming the file; one made from another
    upstream artefact than the one beside it (a mixed folder) is refused unless ``force``."""
    d = Path(folder)
    if not d.is_dir():
        raise InputError("not a folder (give the folder that `robomill run -o` wrote)",
                         file=str(d))
    paths = {n: _require(d, n) for n in REQUIRED}
    pl = read_json(paths["placement.json"], "placement", 1)
    pl_sha = sha256_file(paths["placement.json"])
    de = read_json(paths["design.json"], "design", 1, force=force,
                   expected_inputs={"placement": pl_sha})
    de_sha = sha256_file(paths["design.json"])
    from robomill.simulate import read_simulation
    si = read_simulation(paths["simulation.npz"], force=force,
                         expected_inputs={"placement": pl_sha, "design": de_sha})
    co = read_npz(paths["compensation.npz"], "compensation", 1, force=force,
                  expected_inputs={"simulation": sha256_file(paths["simulation.npz"])})
    for name, art, keys in (
            ("simulation.npz", si, ("revolution_time_s", "revolution_force_min_N",
                                    "revolution_force_max_N", "revolution_force_peak_N",
                                    "engagement_time_s", "engagement_force_N",
                                    "first_engagement_s", "path_s_mm", "tcp_ideal_mm",
                                    "deflection_mm", "kind", "world_T_workpiece")),
            ("compensation.npz", co, ("path_s_mm", "residual_mm", "axes_deg", "kind"))):
        missing = [k for k in keys if k not in art.arrays]
        if missing:
            raise ArtefactError(f"lacks the arrays {', '.join(missing)}", file=str(d / name))
    # only the arrays the sections draw are held while the figures are made (a one-hour
    # program's simulation.npz is ~1 kB a sample, most of it C(q) and the world copies)
    si = replace(si, arrays={k: v for k, v in si.arrays.items() if k in REPORT_ARRAYS[0]})
    co = replace(co, arrays={k: v for k, v in co.arrays.items() if k in REPORT_ARRAYS[1]})
    run_summary = _optional_json(d / "run.json")
    sim_summary = _optional_json(d / "simulation.json")
    pngs = {}
    for n in ("placement.png", "stock.png"):
        p = d / n
        data = p.read_bytes() if p.is_file() else None
        if data is not None and not data.startswith(b"\x89PNG\r\n\x1a\n"):
            raise ArtefactError("not a PNG image", file=str(p))
        pngs[n] = data
    programs = tuple(sorted(p.name for p in d.iterdir()
                            if p.is_file() and p.suffix.lower() in (".src", ".dat")))
    return RunArtefacts(d, pl, de, si, co, run_summary, sim_summary, pngs["placement.png"],
                        pngs["stock.png"], programs)


def _packaged_robot_sha() -> str:
    from robomill.robot import DEFAULT_ROBOT_RESOURCE
    return sha256_bytes(resources.files("robomill.data").joinpath(DEFAULT_ROBOT_RESOURCE)
                        .read_bytes())


def _stock_boxes(run: RunArtefacts, apt_file: str | Path | None, force: bool
                 ) -> tuple[list[tuple[list[float], list[float]]], bool, str]:
    """Stock boxes in the workpiece frame, whether they are only the bounding box, and
    where they come from."""
    if apt_file is not None:
        want = (run.placement.inputs.get("apt") or {}).get("sha256")
        have = sha256_file(apt_file)
        if want is not None and have != want and not force:
            raise ArtefactError(
                f"the run was made from another APT file (sha256 {want[:12]}…, this one is "
                f"{have[:12]}…); give the run's APT file or pass --force", file=str(apt_file))
        from robomill.apt import read_apt
        tp = read_apt(apt_file)
        solids = tp.stock.solids if tp.stock else ()
        boxes = [(list(b.min_mm), list(b.max_mm)) for b in (tp.stock.boxes if tp.stock else ())]
        if boxes and len(boxes) == len(solids):
            return boxes, False, f"the stock boxes of {Path(apt_file).name}"
        why = (f"{Path(apt_file).name} has mesh (STL) stock" if solids
               else f"{Path(apt_file).name} has no stock annotation")
    else:
        why = "give the APT file (--apt) for its stock boxes"
    bb = run.placement.data.get("stock_bbox_workpiece_mm")
    if bb and len(bb) == 2:
        return [(list(bb[0]), list(bb[1]))], True, \
            f"the stock's bounding box from placement.json ({why})"
    return [], True, "no stock recorded"


# ----------------------------------------------------------------------------------------
# HTML pieces
# ----------------------------------------------------------------------------------------

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1240px;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;border-bottom:1px solid #ccc;
padding-bottom:.2em;margin-top:2em}h3{font-size:1.05em}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:.9em;color:#444;margin-top:.3em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.warning{color:#8a5a00}.error{color:#b00020}nav a{margin-right:1em}
code{background:#f5f5f5;padding:0 .2em}
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            return "–"
        if f != 0.0 and (abs(f) < 1e-4 or abs(f) >= 1e7):
            return f"{f:.{max(digits - 1, 1)}e}"
        if abs(f) >= 1000.0:  # speeds, positions: a decimal is below what matters
            digits = min(digits, 1)
        elif abs(f) >= 100.0:
            digits = min(digits, 2)
        return f"{f:.{digits}f}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x, digits) for x in v)
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x, digits)}" for k, x in v.items())
    return str(v)


def _table(rows: Sequence[Sequence[Any]], header: Sequence[str] | None = None) -> str:
    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>")
    for r in rows:
        cells = []
        for c in r:
            num = isinstance(c, (int, float, np.integer, np.floating)) and not isinstance(c, bool)
            text = _fmt(c) if not isinstance(c, str) else c
            cells.append(f"<td class=\"num\">{_e(text)}</td>" if num else f"<td>{_e(text)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


def _kv_table(rows: Sequence[tuple[str, Any, str]]) -> str:
    """Rows of (quantity, value, unit)."""
    return _table([(q, v, u) for q, v, u in rows], ("quantity", "value", "unit"))


def _img(png: bytes, alt: str) -> str:
    return (f'<img alt="{_e(alt)}" src="data:image/png;base64,'
            f'{base64.b64encode(png).decode("ascii")}">')


def _figure(png: bytes, alt: str, caption: str) -> str:
    return f"<figure>{_img(png, alt)}<figcaption>{_e(caption)}</figcaption></figure>"


def _section(sid: str, title: str, body: str) -> str:
    return f'<section id="{sid}"><h2>{_e(title)}</h2>{body}</section>'


def _p(text: str) -> str:
    return f"<p>{_e(text)}</p>"


# ----------------------------------------------------------------------------------------
# the report
# ----------------------------------------------------------------------------------------

def _feed_poses(kind: np.ndarray, n: int) -> list[int]:
    """``n`` sample indices spread over the feed moves (first, last and between)."""
    feed = np.flatnonzero(kind == KIND_FEED)
    if feed.size == 0:
        feed = np.arange(kind.size)
    if feed.size == 0:
        return []
    picks = np.unique(np.round(np.linspace(0, feed.size - 1, min(n, feed.size))).astype(int))
    return [int(feed[i]) for i in picks]


def robot_chain_world(robot, axes_deg: np.ndarray, world_T_base: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The robot's link chain at KUKA axis angles ``axes_deg`` (deg): the base origin, the
    origins of Table 1's frames 1..8 and the TCP, in the world frame (10, 3), mm; and
    ``base_T_frame`` of frames 1..8 and the TCP (9, 4, 4) from the kinematic model."""
    q = robot.q_from_axes(np.radians(np.asarray(axes_deg, dtype=np.float64)))
    poses = robot.frame_poses(q)
    pts = np.vstack([[0.0, 0.0, 0.0], poses[:, :3, 3]])
    return figs.transform_points(world_T_base, pts), poses


def feed_runs(kind: np.ndarray, line: np.ndarray | None) -> list[tuple[int, int, str]]:
    """The stretches of consecutive feed-move samples (a slot, a pass): ``(start, stop,
    APT lines)`` with ``stop`` exclusive."""
    out = []
    for a, b in figs.runs(np.asarray(kind) == KIND_FEED):
        if line is None:
            lines = "–"
        else:
            lo, hi = int(np.min(line[a:b])), int(np.max(line[a:b]))
            lines = str(lo) if lo == hi else f"{lo} – {hi}"
        out.append((a, b, lines))
    return out


_SUFFIX_UNITS = (("_mm3_s", "mm³/s"), ("_mm3", "mm³"), ("_mm", "mm"), ("_N", "N"),
                 ("_s", "s"), ("_deg", "deg"), ("_rad", "rad"), ("_rpm", "1/min"))


def _scalar_rows(payload: dict, units: dict) -> list[tuple[str, Any, str]]:
    """(field, value, unit) for the scalar fields of an artefact's payload; the unit from
    the artefact's ``units`` or, failing that, from the field name's suffix."""
    rows = []
    for k in sorted(payload):
        v = payload[k]
        if isinstance(v, (dict, list)):
            continue
        unit = units.get(k)
        if unit is None:
            unit = next((u for suf, u in _SUFFIX_UNITS if k.endswith(suf)), "")
        rows.append((k, v, unit))
    return rows


def _envelope_world(envelope: Sequence[dict], world_T_base: np.ndarray,
                    base_T_frames: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The cell's envelope capsules (cell.py's Capsule: points in frame 0 = base, 1..8 =
    Table 1's frames, 9 = TCP) at one pose, in the world frame."""
    out = []
    for c in envelope:
        ends = []
        for f, p in ((c.get("frame0"), c.get("point0_mm")), (c.get("frame1"), c.get("point1_mm"))):
            if not isinstance(f, int) or not 0 <= f <= 9 or p is None:
                break
            base_T_f = np.eye(4) if f == 0 else base_T_frames[f - 1]
            ends.append(figs.transform_points(world_T_base @ base_T_f, np.asarray(p))[0])
        if len(ends) == 2 and c.get("radius_mm") is not None:
            out.append((ends[0], ends[1], float(c["radius_mm"])))
    return out


def _findings_rows(run: RunArtefacts) -> list[tuple[str, str, str, str, str]]:
    rows = []
    sources = (
        ("place", (run.placement.data.get("constraints") or {}).get("findings") or []),
        ("place", (run.placement.data.get("forces") or {}).get("warnings") or []),
        ("design", run.design.data.get("findings") or []),
        ("design", run.design.data.get("warnings") or []),
        ("simulate", run.simulation.data.get("warnings") or []),
        ("compensate", run.compensation.data.get("findings") or []),
        ("compensate", run.compensation.data.get("notes") or []),
    )
    for stage, items in sources:
        for f in items:
            if isinstance(f, dict):
                rows.append((stage, str(f.get("severity", "warning")), str(f.get("kind", "")),
                             "–" if f.get("line") is None else str(f.get("line")),
                             str(f.get("message", ""))))
            else:
                rows.append((stage, "note", "", "–", str(f)))
    return rows


@dataclass(frozen=True)
class _Context:
    """What the sections draw from: the artefacts, their payloads and arrays, the robot,
    the cell and the stock, and the arrays several sections use."""

    run: Any
    pl: Any
    de: Any
    si: Any
    co: Any
    sa: Any
    ca: Any
    robot: Any
    cell: Any
    world_T_base: Any
    world_T_wp: Any
    stock_boxes: Any
    stock_is_bbox: Any
    stock_source: Any
    sim_sum: Any
    tcp: Any
    kind: Any
    axes_deg: Any
    ckind: Any
    cs: Any


def _predicted_error_rows(summary: dict) -> list[tuple[str, Any, str]]:
    """The summary's first rows: the predicted machining error of each cut without and with
    compensation (validation.json via run.json: the program re-simulated on the nominal
    model, machined where the tool is), and the robustness band when a study was run."""
    cuts = (summary.get("validation") or {}).get("cuts") or []
    if not cuts:
        return [("predicted machining error", "not computed (robomill run --validate)", "")]
    rows = []
    for cut in cuts:
        rows.append((f"predicted machining error, cut {cut['cut']} (line {cut['first_line']}):"
                     " max without / with compensation (nominal model)",
                     f"{_fmt(cut['uncompensated_max_mm'])} / {_fmt(cut['compensated_max_mm'])}",
                     "mm"))
        rows.append((f"predicted machining error, cut {cut['cut']}: RMS without / with",
                     f"{_fmt(cut['uncompensated_rms_mm'])} / {_fmt(cut['compensated_rms_mm'])}",
                     "mm"))
    rob = summary.get("robustness") or {}
    for cut in rob.get("cuts", []):
        m = cut["compensated_max_mm"]
        u = cut["uncompensated_max_mm"]
        rows.append((f"on {rob.get('trials')} true robots that differ from the model "
                     f"(docs/validation.md, level 1), cut {cut['cut']}: max error median "
                     "(worst) without / with compensation",
                     f"{_fmt(u['median'])} ({_fmt(u['max'])}) / {_fmt(m['median'])} "
                     f"({_fmt(m['max'])})", "mm"))
    return rows


def _section_summary(c: _Context) -> str:
    """The summary section."""
    run, pl, de, co, sim_sum = c.run, c.pl, c.de, c.co, c.sim_sum
    res_max = co.data.get("max_residual_mm")
    defl_max = co.data.get("max_deflection_mm", sim_sum.get("max_deflection_mm"))
    rows = _predicted_error_rows(run.run_summary or {}) + [
        ("placement: stock centre x, y, bottom z (world)",
         _fmt(pl.get("stock_center_world_mm"), 1), "mm"),
        ("placement: rotation gamma about Z0", pl.get("gamma_deg"), "deg"),
        ("placement: tool rotation about the tool axis", pl.get("tool_rotation_deg"), "deg"),
        ("mean deflection at the placement (default placement)",
         f"{_fmt(pl.get('mean_deflection_mm'))} ({_fmt(pl.get('default_mean_deflection_mm'))})",
         "mm"),
        ("spindle speed", de.get("spindle_rpm"), "1/min"),
        ("feed (feed per tooth)",
         f"{_fmt(de.get('feed_mm_min'), 1)} ({_fmt(de.get('feed_per_tooth_mm'))})",
         "mm/min (mm)"),
        ("axial depth bound a_p,max (b_cr,min)",
         f"{_fmt(de.get('ap_max_mm'), 3)} ({_fmt(de.get('b_cr_min_mm'), 3)})", "mm"),
        ("peak cutting force", sim_sum.get("peak_force_N"), "N"),
        ("max TCP deflection before compensation", defl_max, "mm"),
        ("consistency check: the compensation's residual in its own static model (not a "
         "machining error)", res_max, "mm"),
        ("compensation converged", co.data.get("converged"), ""),
        ("machining time (simulated)", sim_sum.get("machining_time_s"), "s"),
        ("KRL program files", ", ".join(run.program_files) or "none in the folder", ""),
    ]
    return _section("summary", "Summary", _kv_table(rows))


def _section_toolpath(c: _Context) -> str:
    """The toolpath section."""
    run = c.run
    stock_boxes = c.stock_boxes
    stock_is_bbox = c.stock_is_bbox
    stock_source = c.stock_source
    tcp = c.tcp
    kind = c.kind
    png = figs.toolpath_figure(tcp, kind, stock_boxes, stock_is_bbox)
    body = _figure(png, "toolpath and stock", (
        "The ideal tool tip path (sampled every step_mm) in the workpiece frame, mm: feed "
        "moves solid blue, rapid moves dashed grey, the first cut's start green; the stock "
        f"(orange) is {stock_source}."))
    if run.stock_png is not None:
        body += _figure(run.stock_png, "machined stock height map",
                        "The machined stock as the simulation left it (stock.png from "
                        "robomill simulate: the height map of the voxel model, mm).")
    return _section("toolpath", "Toolpath and stock", body)


def _section_cell(c: _Context) -> str:
    """The robot and the workpiece in the cell."""
    ca = c.ca
    robot = c.robot
    cell = c.cell
    world_T_base = c.world_T_base
    world_T_wp = c.world_T_wp
    stock_boxes = c.stock_boxes
    tcp = c.tcp
    kind = c.kind
    axes_deg = c.axes_deg
    ckind = c.ckind
    cs = c.cs
    picks = _feed_poses(ckind, N_CELL_POSES)
    chains, labels, capsules = [], [], []
    envelope_pose = picks[len(picks) // 2] if picks else None
    for i in picks:
        chain, poses = robot_chain_world(robot, axes_deg[i], world_T_base)
        chains.append(chain)
        if i == envelope_pose:
            capsules = _envelope_world(cell.get("envelope") or [], world_T_base, poses)
        labels.append(f"pose at s = {cs[i]:.0f} mm (APT line {int(ca['line'][i])})"
                      if "line" in ca else f"pose at s = {cs[i]:.0f} mm")
    stock_world = [figs.transform_points(world_T_wp, figs.box_corners(lo, hi))
                   for lo, hi in stock_boxes]
    path_world = figs.transform_points(world_T_wp, tcp)
    png = figs.robot_cell_figure(chains, labels, cell, stock_world, path_world, kind,
                                 capsules)
    pose_rows = [(f"s = {cs[i]:.1f} mm", *[float(a) for a in axes_deg[i]]) for i in picks]
    body = _figure(png, "robot and workpiece in the cell", (
        f"The robot ({robot.description.name}, tool length {robot.tool_length_mm:g} mm) at "
        f"{len(picks)} poses along the feed moves of the compensated program, drawn from the "
        "kinematic model: the chain from the robot base through the origins of Table 1's "
        "frames 1 to 8 to the TCP (x), in the world frame, mm; with the cell's table, "
        "workspace box (dotted), obstacles, the placed stock and the feed path (red); "
        "shaded blue: the cell's collision envelope of the robot and spindle (capsules) at "
        "the middle pose."))
    body += _table(pose_rows, ("pose", "A1 (deg)", "A2 (deg)", "A3 (deg)", "A4 (deg)",
                               "A5 (deg)", "A6 (deg)"))
    return _section("cell", "Robot and workpiece in the cell", body)


def _section_placement(c: _Context) -> str:
    """The placement section."""
    run, pl, cell = c.run, c.pl, c.cell
    if run.placement_png is not None:
        body = _figure(run.placement_png, "placement objective map", (
            "The placement objective (mean TCP deflection along the path, mm) over the "
            "stock centre's x and y in the world frame at the chosen z, gamma and tool "
            "rotation (placement.png from robomill place); star: chosen, dot: the cell's "
            "default placement."))
    else:
        body = _figure(figs.placement_figure(pl, cell), "placement starts and result", (
            "No placement.png in the folder: the stock centre (world, mm) of each annealing "
            "start (arrow from start to result), the cell's default placement and the "
            "chosen one, over the table and the workspace box; legend: mean deflection."))
    cons = pl.get("constraints") or {}
    rows = [
        ("world_T_workpiece translation x, y, z",
         _fmt([pl.get("x_mm"), pl.get("y_mm"), pl.get("z_mm")], 1), "mm"),
        ("gamma about Z0", pl.get("gamma_deg"), "deg"),
        ("tool rotation", pl.get("tool_rotation_deg"), "deg"),
        ("KUKA status", pl.get("status_bits", pl.get("status")), ""),
        ("mean / max deflection (objective)",
         f"{_fmt(pl.get('mean_deflection_mm'))} / {_fmt(pl.get('max_deflection_mm'))}", "mm"),
        ("default placement: mean / max deflection",
         f"{_fmt(pl.get('default_mean_deflection_mm'))} / "
         f"{_fmt(pl.get('default_max_deflection_mm'))}", "mm"),
        ("gain over the default placement", pl.get("gain_percent"), "%"),
        ("evaluations of the objective", pl.get("evaluations"), ""),
        ("final check: feasible, reachable", f"{_fmt(cons.get('feasible'))}, "
                                             f"{_fmt(cons.get('reachable'))}", ""),
        ("min joint-limit margin (required)",
         f"{_fmt(cons.get('min_limit_margin_deg'), 2)} "
         f"({_fmt(cons.get('limit_margin_required_deg'), 2)})", "deg"),
        ("min wrist angle A5 (required)", f"{_fmt(cons.get('min_wrist_deg'), 2)} "
                                          f"({_fmt(cons.get('wrist_required_deg'), 2)})", "deg"),
        ("min elbow angle (required)", f"{_fmt(cons.get('min_elbow_deg'), 2)} "
                                       f"({_fmt(cons.get('elbow_required_deg'), 2)})", "deg"),
        ("min clearance above the required", cons.get("min_clearance_excess_mm"), "mm"),
        ("closest pair", " / ".join(map(str, cons.get("min_clearance_between") or [])), ""),
    ]
    body += _kv_table(rows)
    starts = pl.get("starts") or []
    if starts:
        body += "<h3>Annealing starts</h3>" + _table(
            [(s.get("start"), s.get("feasible"), s.get("mean_deflection_mm"),
              s.get("evaluations"), _fmt(s.get("v"), 2)) for s in starts],
            ("start", "feasible", "mean deflection (mm)", "evaluations",
             "result x, y, z (mm), gamma, tool rotation (deg)"))
    return _section("placement", "Placement", body)


def _section_lobes(c: _Context) -> str:
    """The lobes section."""
    de = c.de
    png = figs.lobes_figure(de.get("lobes") or [], float(de.get("spindle_rpm") or 0.0),
                            float(de.get("ap_max_mm") or 0.0), de.get("b_cr_min_mm"),
                            de.get("stability_reserve") or [])
    body = _figure(png, "stability lobes", (
        "Critical axial depth of cut (mm) over the spindle speed (1/min) for each feed "
        "direction (world XY) and pose that design evaluated (design.json's lobes; gaps: "
        "stable at any depth); star: the chosen speed and the depth bound a_p,max (with "
        "the safety factor); diamonds: the programmed depths of the moves; dashed: the "
        "absolute stability limit b_cr,min."))
    rows = [
        ("spindle speed (programmed in the APT)",
         f"{_fmt(de.get('spindle_rpm'), 0)} ({_fmt(de.get('programmed_rpm'), 0)})", "1/min"),
        ("speed range searched", _fmt(de.get("rpm_range"), 0), "1/min"),
        ("feed, feed per tooth", f"{_fmt(de.get('feed_mm_min'), 1)}, "
                                 f"{_fmt(de.get('feed_per_tooth_mm'))}", "mm/min, mm"),
        ("a_p,max, b_cr,min", f"{_fmt(de.get('ap_max_mm'), 3)}, {_fmt(de.get('b_cr_min_mm'), 3)}",
         "mm"),
        ("radial depth a_e by feed direction", _fmt(de.get("ae_by_direction"), 2), "deg: mm"),
        ("material, flutes, diameter", f"{de.get('material')}, {de.get('flutes')}, "
                                       f"{_fmt(de.get('diameter_mm'), 2)}", "–, –, mm"),
    ]
    body += _kv_table(rows)
    sr = de.get("stability_reserve") or []
    if sr:
        body += "<h3>Stability reserve per move</h3>" + _table(
            [(r.get("line"), r.get("direction_deg"), r.get("ap_mm"), r.get("b_cr_mm"),
              r.get("stability_reserve")) for r in sr],
            ("APT line", "direction (deg)", "a_p (mm)", "b_cr (mm)",
             "reserve b_cr / a_p"))
    return _section("lobes", "Stability lobes", body)


def _section_forces(c: _Context) -> str:
    """The forces section."""
    pl, de, si, sa, sim_sum = c.pl, c.de, c.si, c.sa, c.sim_sum
    rev_t = np.asarray(sa["revolution_time_s"], dtype=np.float64).reshape(-1, 2)
    F_lo = np.asarray(sa["revolution_force_min_N"], dtype=np.float64)
    F_hi = np.asarray(sa["revolution_force_max_N"], dtype=np.float64)
    F_peak = np.asarray(sa["revolution_force_peak_N"], dtype=np.float64)
    t = np.asarray(sa["engagement_time_s"], dtype=np.float64)
    F = np.asarray(sa["engagement_force_N"], dtype=np.float64).reshape(-1, 3)
    fe = np.asarray(sa["first_engagement_s"], dtype=np.float64)
    rpm = float(de.get("spindle_rpm") or 0.0)
    sim_rpm = np.asarray(sa.get("spindle_rpm", np.zeros(0)), dtype=np.float64)
    if rpm <= 0 and np.any(sim_rpm > 0):
        rpm = float(np.nanmax(sim_rpm))
    rev_s = 60.0 / rpm if rpm > 0 else 0.0
    window = (float(fe[0]), float(fe[1])) if fe.size == 2 and t.size and rev_s > 0 else None
    feed_mm_s = float(de.get("feed_mm_min") or 0.0) / 60.0
    radius = (pl.get("tool") or {}).get("radius_mm")
    diameter = float(de.get("diameter_mm") or (2.0 * radius if radius else 0.0))
    # each zoom: about the time to feed 1.2 tool diameters (the tool's way into the cut),
    # at most the engagement's length (and at least 20 revolutions)
    zoom_s = 1.2 * diameter / feed_mm_s if feed_mm_s > 0 and diameter > 0 else 50.0 * rev_s
    if window is not None:
        zoom_s = min(zoom_s, max(window[1] - window[0], 20.0 * rev_s))
    png = figs.forces_figure(t, F, sa.get("sample_time_s"), sa.get("force_mean_N"), window,
                             zoom_s, revolutions=(rev_t, F_lo, F_hi, F_peak))
    cap = ("Top: the cutting force on the tool (N, workpiece axes: Fx, Fy, Fz) over the "
           "simulated time (s): the band from its minimum to its maximum in each spindle "
           "revolution (simulation.npz keeps per-revolution statistics, not every step), "
           "black: the peak |F| per revolution; red: the mean over a revolution at each path "
           "sample.")
    if window is not None:
        cap += (f" Bottom: zooms (grey in the top plot) on the tool entering ({window[0]:.3f} s) "
                f"and leaving ({window[1]:.3f} s) the first engagement, about the time to feed "
                f"{zoom_s * feed_mm_s:.1f} mm, as in the paper's Fig. 5.")
    elif F_peak.size and np.any(F_peak != 0.0):
        cap += " No spindle speed recorded (design.json, simulation.npz): no zooms."
    else:
        cap += " The tool never engages the stock: no zooms."
    body = _figure(png, "forces over time", cap)
    rows = [
        ("peak |F|", float(F_peak.max()) if F_peak.size else None, "N"),
        ("time steps, steps per revolution",
         f"{sim_sum.get('time_steps', si.data.get('time_steps', '–'))}, "
         f"{si.options.get('steps_per_rev', '–')}", ""),
        ("simulated time", sim_sum.get("simulated_time_s"), "s"),
        ("removed volume", sim_sum.get("removed_volume_mm3"), "mm³"),
        ("voxel edge", si.options.get("voxel_mm"), "mm"),
        ("dynamics (vibration feeds back into the chip)", si.options.get("dynamics"), ""),
    ]
    body += _kv_table(rows)
    body += "<h3>Simulation summary</h3>" + _kv_table(
        _scalar_rows(si.data, si.meta.get("units") or {}))
    return _section("forces", "Forces over time", body)


def _section_deflection(c: _Context) -> str:
    """The deflection section."""
    co, sa, ca, kind, ckind, cs = c.co, c.sa, c.ca, c.kind, c.ckind, c.cs
    s = np.asarray(sa["path_s_mm"], dtype=np.float64)
    dfl = np.asarray(sa["deflection_mm"], dtype=np.float64)
    res = np.asarray(ca["residual_mm"], dtype=np.float64)
    png = figs.deflection_figure(s, kind, dfl, cs, res, ckind)
    body = _figure(png, "deflection before and after compensation", (
        "The TCP deflection predicted along the path length s (mm) without compensation "
        "(simulation.npz: static plus the dynamic mean, workpiece axes, mm) and the residual "
        "error predicted for the compensated program (compensation.npz: ideal minus actual "
        "TCP in the compensation's own static model, mm: a consistency check, not the "
        "machining error, which the summary gives); grey bands: rapid moves."))
    feed = kind == KIND_FEED
    cfeed = ckind == KIND_FEED
    dmag, rmag = np.linalg.norm(dfl, axis=1), np.linalg.norm(res, axis=1)

    def stats(x: np.ndarray) -> tuple[float | None, float | None]:
        return (float(x.max()), float(np.sqrt(np.mean(x * x)))) if x.size else (None, None)

    (dmax, drms), (rmax, rrms) = stats(dmag[feed]), stats(rmag[cfeed])
    body += _table([("before compensation", dmax, drms), ("after compensation", rmax, rrms)],
                   ("feed moves", "max |error| (mm)", "RMS |error| (mm)"))
    runs = feed_runs(kind, np.asarray(sa["line"]) if "line" in sa else None)
    if runs:
        rows = []
        for k, (a, b, lines) in enumerate(runs):
            s0, s1 = float(s[a]), float(s[b - 1])
            after = rmag[cfeed & (cs >= s0 - 1e-9) & (cs <= s1 + 1e-9)]
            rows.append((k + 1, lines, f"{s0:.1f} – {s1:.1f}", float(dmag[a:b].max()),
                         float(after.max()) if after.size else None))
        body += "<h3>Per stretch of feed moves</h3>" + _table(rows, (
            "stretch", "APT lines", "path s (mm)", "max |deflection| before (mm)",
            "max |residual| after (mm)"))
    its = co.data.get("iterations") or []
    if its:
        body += "<h3>Compensation iterations</h3>" + _table(
            [(i.get("iteration"), i.get("max_residual_mm"), i.get("rms_residual_mm"),
              i.get("max_residual_rot_rad"), i.get("max_change_mm"), i.get("max_change_rad"))
             for i in its],
            ("iteration", "max residual (mm)", "RMS residual (mm)", "max residual rot (rad)",
             "max change (mm)", "max change (rad)"))
        body += _p("Iteration 0 is eq. 11 alone (mirroring the deflection once); converged: "
                   f"{_fmt(co.data.get('converged'))}.")
    curve = (c.run.run_summary or {}).get("model_error_curve")
    if curve:
        body += "<h3>Gain of the compensation over the size of the model error</h3>"
        body += _figure(figs.model_error_figure(curve), "gain versus model error", (
            "The ideal and the compensated program machined by true robots that differ "
            "from the model by the documented level 1 (stiffnesses, coefficients, masses, "
            "damping, flange distance, kinematics, lost motion; docs/validation.md) times "
            "each level, re-simulated in full (validation.json's model_error_curve): the "
            "median and worst max error per cut, mm, and the median gain, %."))
    return _section("deflection", "Deflection before and after compensation", body)


def _section_joints(c: _Context) -> str:
    """The joints section."""
    co, robot, axes_deg, ckind, cs = c.co, c.robot, c.axes_deg, c.ckind, c.cs
    lo = np.degrees(robot.axes_min_rad)
    hi = np.degrees(robot.axes_max_rad)
    margin = np.minimum(axes_deg - lo, hi - axes_deg)
    req = (co.data.get("limits") or {}).get("joint_margin_deg")
    png = figs.joints_figure(cs, ckind, axes_deg, lo, hi, margin,
                             None if req is None else float(req))
    body = _figure(png, "axis angles and limit margins", (
        "The KUKA axis angles A1 to A6 (deg) of the compensated program along the path "
        "length s (mm), and each axis' distance to its nearer limit (deg; limits from the "
        "robot description); dashed: the margin compensate requires; grey bands: rapids."))
    rows = []
    for k in range(axes_deg.shape[1]):
        j = int(np.argmin(margin[:, k]))
        rows.append((f"A{k + 1}", float(lo[k]), float(hi[k]), float(axes_deg[:, k].min()),
                     float(axes_deg[:, k].max()), float(margin[j, k]), float(cs[j])))
    body += _table(rows, ("axis", "min limit (deg)", "max limit (deg)", "min angle (deg)",
                          "max angle (deg)", "smallest margin (deg)", "at s (mm)"))
    return _section("joints", "Axis angles and limit margins", body)


def _section_figures(c: _Context) -> str:
    """The figures robomill run recorded (run.json)."""
    run = c.run
    if run.run_summary is not None:
        rows = []
        for group in ("placement", "design", "simulation", "compensation"):
            for k, v in sorted((run.run_summary.get(group) or {}).items()):
                rows.append((group, k, _fmt(v)))
        body = _p("The figures robomill run recorded (run.json); field names carry their "
                  "units.") + _table(rows, ("stage", "field", "value"))
    else:
        body = _p("No run.json in the folder (the stages were run one by one).")
    return _section("figures", "Figures of the run", body)


def _section_findings(c: _Context) -> str:
    """The findings section."""
    run = c.run
    fr = _findings_rows(run)
    body = (_table(fr, ("stage", "severity", "kind", "APT line", "message")) if fr
            else _p("No findings or warnings."))
    return _section("findings", "Findings and warnings", body)


def _section_inputs(c: _Context) -> str:
    """The inputs section."""
    run = c.run
    rows = []
    for label, art in (("placement.json", run.placement), ("design.json", run.design),
                       ("simulation.npz", run.simulation),
                       ("compensation.npz", run.compensation)):
        for k, v in sorted(art.inputs.items()):
            rows.append((label, k, (v or {}).get("sha256", "–")))
    body = _p("The sha256 of the inputs each artefact records.") + _table(
        rows, ("artefact", "input", "sha256"))
    opts = []
    for label, art in (("place", run.placement), ("design", run.design),
                       ("simulate", run.simulation), ("compensate", run.compensation)):
        opts.append((label, json.dumps(art.options, sort_keys=True)))
    body += "<h3>Options</h3>" + _table(opts, ("stage", "options"))
    return _section("inputs", "Inputs and options", body)


# in the order of SECTIONS
_SECTIONS = (_section_summary, _section_toolpath, _section_cell, _section_placement,
             _section_lobes, _section_forces, _section_deflection, _section_joints,
             _section_figures, _section_findings, _section_inputs)


def build_report(folder: str | Path, *, apt_file: str | Path | None = None,
                 robot_file: str | Path | None = None, force: bool = False) -> bytes:
    """The HTML report (UTF-8 bytes) of the run folder ``folder``; see the module
    docstring for what it reads. ``apt_file``: the run's APT file (for its stock boxes);
    ``robot_file``: the robot description the run used, when not the packaged one."""
    run = read_run(folder, force=force)
    pl, de, si, co = (run.placement.data, run.design.data, run.simulation, run.compensation)
    sa, ca = si.arrays, co.arrays

    # robot: the one the compensation was made with
    from robomill.robot import build_robot
    want_robot = (co.inputs.get("robot") or {}).get("sha256")
    have_robot = _packaged_robot_sha() if robot_file is None else sha256_file(robot_file)
    if want_robot is not None and want_robot != have_robot and not force:
        raise ArtefactError(
            "compensation.npz was made with another robot description (sha256 "
            f"{want_robot[:12]}…, the {'packaged' if robot_file is None else 'given'} one is "
            f"{have_robot[:12]}…); pass the run's robot file", file=str(run.compensation.path))
    tool_length = co.data.get("tool_length_mm")
    robot = build_robot(robot_file, None if tool_length is None else float(tool_length))

    stock_boxes, stock_is_bbox, stock_source = _stock_boxes(run, apt_file, force)
    cell = pl.get("cell") or {}
    world_T_base = np.asarray(cell.get("world_T_base", np.eye(4)), dtype=np.float64)
    world_T_wp = np.asarray(ca.get("world_T_workpiece", sa["world_T_workpiece"]),
                            dtype=np.float64)

    sim_sum = run.simulation_summary or si.data
    tcp = np.asarray(sa["tcp_ideal_mm"], dtype=np.float64)
    kind = np.asarray(sa["kind"])
    axes_deg = np.asarray(ca["axes_deg"], dtype=np.float64)
    ckind = np.asarray(ca["kind"])
    cs = np.asarray(ca["path_s_mm"], dtype=np.float64)
    c = _Context(run=run, pl=pl, de=de, si=si, co=co, sa=sa, ca=ca, robot=robot, cell=cell,
                 world_T_base=world_T_base, world_T_wp=world_T_wp, stock_boxes=stock_boxes,
                 stock_is_bbox=stock_is_bbox, stock_source=stock_source, sim_sum=sim_sum,
                 tcp=tcp, kind=kind, axes_deg=axes_deg, ckind=ckind, cs=cs)


    name = run.program_files[0].rsplit(".", 1)[0] if run.program_files else run.folder.name
    title = f"robomill report: {name}"
    nav = "".join(f'<a href="#{s}">{s}</a>' for s in SECTIONS)
    head = (f"<h1>{_e(title)}</h1><p>robomill {_e(__version__)}; artefacts of the run "
            f"folder <code>{_e(run.folder.name)}</code> (units mm, N, s, deg; "
            "<em>workpiece</em>: the APT program's frame, <em>world</em>: the robot base "
            f"frame).</p><nav>{nav}</nav>")
    parts = [head] + [f(c) for f in _SECTIONS]

    doc = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
           f'<meta http-equiv="Content-Security-Policy" content="{CSP}">\n'
           '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
           f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
           + "\n".join(parts) + "\n</body>\n</html>\n")
    return doc.encode("utf-8")
