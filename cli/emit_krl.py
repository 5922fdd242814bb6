"""``robomill emit-krl``: write the KUKA KRL program of a compensated path."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import click
import numpy as np

from robomill.artefacts import atomic_write_files, check_outputs, read_npz, sha256_file
from robomill.compensate import SafetyLimits
from robomill.krl import emit_program, program_from_arrays
from robomill.errors import Finding, InputError, UnsafeJobError
from robomill.krl import check_name, frame_text, load_krl_config
from robomill.robot import build_robot

from .common import (EXIT_CODES_HELP, force_option, get_ctx, handle_errors, json_option,
                     print_json)
from .compensate import robot_digest


def _krl_check(robot, files: dict[str, bytes], name: str, cfg, job, limits):
    """``robomill krl-check`` on the program as it is about to be written (docs/krl-check.md):
    read back by the virtual controller from a scratch folder, with the frames robomill
    assumed standing in for BASE_DATA[n] / TOOL_DATA[n]."""
    import tempfile

    from robomill.krl import check_krl_program, read_krl_program

    from robomill.errors import RobomillIOError

    with tempfile.TemporaryDirectory(prefix="robomill-krl-check-") as d:
        for k, v in files.items():
            try:
                (Path(d) / k).write_bytes(v)
            except OSError as e:
                raise RobomillIOError(f"{Path(d) / k}: cannot write the program for "
                                      f"krl-check: {e.strerror or e}") from None
        prog = read_krl_program(
            Path(d) / f"{name}.src",
            base_data=None if cfg.base_index is None else {cfg.base_index: job.base_frame},
            tool_data=None if cfg.tool_index is None else {cfg.tool_index: job.tool_frame})
    return check_krl_program(robot, prog, limits)


def _limits(payload: dict) -> SafetyLimits:
    """The safety limits of the check: robomill's defaults, or the compensation's where they
    are stricter (an artefact cannot loosen the margins it is checked against)."""
    default = SafetyLimits()
    d = payload.get("limits")
    if not isinstance(d, dict):
        return default
    try:
        rec = SafetyLimits(**{k: float(v) for k, v in d.items()})
    except (TypeError, ValueError):
        return default
    kw = {k: max(getattr(rec, k), getattr(default, k))
          for k in ("joint_margin_deg", "wrist_deg", "elbow_deg", "shoulder_mm")}
    kw["speed_fraction"] = min(rec.speed_fraction, default.speed_fraction)
    return SafetyLimits(**kw)


def _stock_and_home_findings(robot, cell, cfg, job, prog, axes_rad, apt_file, inputs,
                             compensation) -> list:
    """The checks emit-krl adds to the cell's (docs/krl.md, "What emit-krl checks"): with
    --apt, the stock where the compensation's placement puts it (inside the workspace, not
    in the table or an obstacle); the PTP motions from HOME to the start pose and from the
    last pose back to HOME against the cell (and, with --apt, the stock)."""
    from robomill.place import ptp_collisions, stock_cell_findings, stock_world_boxes

    out = []
    stock_world = tool = None
    if apt_file is not None:
        from robomill.apt import read_apt
        from robomill.place.placement import stock_boxes, tool_geometry

        want = (inputs.get("apt") or {}).get("sha256")
        if sha256_file(apt_file) != want:
            raise InputError("not the APT file the compensation was made from (its sha256 "
                             f"differs from the one {Path(compensation).name} records)",
                             file=apt_file)
        tp = read_apt(apt_file)
        stock = stock_boxes(tp)
        out += stock_cell_findings(cell, stock, prog.world_T_workpiece)
        stock_world = stock_world_boxes(stock, prog.world_T_workpiece)
        tool = tool_geometry(tp, robot)
    from robomill.krl import ptp_motions
    for what, a, b, line in ptp_motions(job, prog, cfg):
        out += ptp_collisions(robot, cell, what, a, b, tool=tool, stock_world=stock_world,
                              line=line)
    return out


@click.command("emit-krl", epilog=EXIT_CODES_HELP)
@click.argument("compensation", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The main program to write, FOLDER/NAME.src (NAME: the KRL program name, "
                   "at most 24 letters, digits and _).")
@click.option("--krl-config", "krl_config", type=click.Path(dir_okay=False), default=None,
              help="Cell KRL config TOML: snippets, C_DIS, speeds, split bounds, indices "
                   "(docs/krl.md; default: robomill's).")
@click.option("--base-index", type=click.IntRange(0, 32), default=None,
              help="Write $BASE = BASE_DATA[n] instead of the placement's frame.")
@click.option("--tool-index", type=click.IntRange(0, 16), default=None,
              help="Write $TOOL = TOOL_DATA[n] instead of the tool's frame (the program "
                   "still states the frame robomill assumed, in a comment).")
@click.option("--motion", type=click.Choice(["spline", "lin"]), default=None,
              help="spline (default; KSS 8.3+): SPLINE blocks of SPL targets through every "
                   "compensated point; lin: LIN ... C_DIS for older controllers, the points "
                   "thinned within 0.002 mm and 0.002 deg, and every block shorter than one "
                   "interpolation cycle at its speed reported as a warning.")
@click.option("--load-index", type=click.IntRange(0, 16), default=None,
              help="Write $LOAD = LOAD_DATA[n] instead of the robot file's payload (mass, "
                   "centre of mass, inertia).")
@click.option("--cell", "cell_file", type=click.Path(dir_okay=False), default=None,
              help="The cell the job was placed in (default: the built-in one): every pose "
                   "written is checked again against its table and obstacles.")
@click.option("--apt", "apt_file", type=click.Path(dir_okay=False), default=None,
              help="The job's APT file (the one the compensation was made from): the stock "
                   "is then checked too (inside the workspace, clear of the table, and of "
                   "the robot and tool on the PTPs from and to HOME).")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False), default=None,
              help="Robot description TOML for the check of the printed poses (default: the "
                   "packaged KR 240 R2500; must be the one compensate used).")
@force_option
@json_option
@handle_errors
def command(compensation: str, output: str, krl_config: str | None, base_index: int | None,
            tool_index: int | None, motion: str | None, load_index: int | None,
            cell_file: str | None, apt_file: str | None, robot_file: str | None,
            force: bool, as_json: bool) -> None:
    """Write the KRL program of COMPENSATION (a compensation.npz).

    Reads COMPENSATION, the cell KRL config (--krl-config) and the robot description;
    writes OUTPUT = FOLDER/NAME.src and FOLDER/NAME.dat, and for long programs the parts
    NAME_P01.src/.dat ... that NAME.src calls in order, all or none. The program is read
    back before writing: its poses must match within the printed resolution, and every
    pose as printed is checked again on the robot model (reachable, joint limits,
    singularities, status, joint speeds at the speeds written). If a finding is an error
    nothing is written and the exit code is 1. Parts NAME_Pnn of an earlier run that the
    new program does not call are removed. Same inputs, same bytes.
    """
    c = get_ctx()
    out = Path(output)
    if out.suffix.lower() != ".src":
        raise InputError("the output must be a .src file", text=output,
                         expected="FOLDER/NAME.src")
    name = check_name(out.stem, f"program name (from {out.name})")
    ext = out.suffix[1:]
    dat = out.with_suffix("." + ("DAT" if ext.isupper() else "dat"))
    inputs = {"COMPENSATION": compensation, "--krl-config": krl_config, "--robot": robot_file,
              "--apt": apt_file,
              "--cell": cell_file}
    check_outputs({"-o": output, f"the data list {dat.name} beside -o": dat}, inputs)
    # parts NAME_Pnn.src/.dat are written (or, left from a longer program, removed) beside
    # -o: none of them may be an input either
    parts = [p for p in (out.parent if str(out.parent) else Path(".")).glob(f"{name}_P*")
             if p.suffix.lower() in (".src", ".dat")]
    check_outputs({f"the part {p.name} beside -o": p for p in parts}, inputs)
    cfg = load_krl_config(krl_config)
    if base_index is not None:
        cfg = replace(cfg, base_index=base_index)
    if tool_index is not None:
        cfg = replace(cfg, tool_index=tool_index)
    if load_index is not None:
        cfg = replace(cfg, load_index=load_index)
    if motion is not None:
        cfg = replace(cfg, motion=motion)
    art = read_npz(compensation, "compensation", 1,
                   expected_inputs={"robot": robot_digest(robot_file)}, force=force)
    errors = [f for f in art.data.get("findings", []) if f.get("severity") == "error"]
    if errors and not force:
        raise InputError(f"the compensation records {len(errors)} error findings",
                         file=compensation)
    from robomill.artefacts import check_number

    L = art.data.get("tool_length_mm")
    L = None if L is None else check_number(L, file=compensation, field="tool_length_mm",
                                            minimum=0.0, maximum=5000.0)
    robot = build_robot(robot_file, L)
    prog = program_from_arrays(art.arrays, art.data, compensation)
    tool_rec = np.asarray(art.arrays["kuka_flange_T_tool"])
    # the program holds what emit-krl reads of the arrays: the rest is not kept through
    # the checks (on a one-hour program ~55 MB)
    art = replace(art, arrays={})
    if np.abs(tool_rec - robot.kuka_flange_T_tool()).max() > 1e-9 and not force:
        raise InputError("the compensation's tool frame is not that of the robot model",
                         file=compensation)
    it = art.data.get("iterations") or []
    res_txt = (f"{it[-1]['max_residual_mm']:.4f} mm after {it[-1]['iteration']} iterations"
               if it else "not recorded")
    inputs = art.inputs
    comments = (
        f"compensated toolpath: apt sha256 {str((inputs.get('apt') or {}).get('sha256'))[:16]}",
        f"compensation.npz sha256 {sha256_file(compensation)[:16]}",
        f"predicted residual (max) {res_txt}",
        f"tool length {robot.tool_length_mm:g} mm; $BASE = workpiece frame in the robot base",
        f"robot model: KUKA's FLANGE {robot.flange_distance_mm:g} mm from the wrist centre "
        f"(robot file); compare $TOOL with the measured TOOL_DATA",
    )
    limits = _limits(art.data)
    files, job, findings = emit_program(robot, prog, name, cfg, comments=comments,
                                        limits=limits)
    # the placement is not trusted: the arm and the tool at every pose written must clear
    # the cell's table and obstacles (an edited placement.json reaches this far otherwise)
    from robomill.cell import load_cell
    from robomill.place import cell_collisions
    cell = load_cell(cell_file)
    axes_rad = prog.axes_rad  # the compensation's axes_deg in radians
    findings = list(findings) + cell_collisions(robot, cell, axes_rad, prog.line)
    findings += _stock_and_home_findings(robot, cell, cfg, job, prog, axes_rad, apt_file,
                                         art.inputs, compensation)
    errs = [f for f in findings if f.severity == "error"]
    if errs:
        raise UnsafeJobError(f"{compensation}: the program is not safe to run; no KRL "
                             "written", findings)
    kc = _krl_check(robot, files, name, cfg, job, limits)
    if kc.errors:  # what the virtual controller makes of the program differs: refuse it
        raise UnsafeJobError(
            f"{compensation}: krl-check finds the program not safe to run; no KRL written",
            [Finding(f.kind, f"{f.where}: {f.message}", None) for f in kc.errors])
    folder = out.parent
    if out.suffix != ".src":  # -o NAME.SRC: the files keep the case asked for
        files = {k[:-4] + k[-4:].upper(): v for k, v in files.items()}
    atomic_write_files({folder / k: v for k, v in files.items()})
    # parts of an earlier, longer program of the same name would be left behind, uncalled
    stale = sorted(p for p in folder.glob(f"{name}_P[0-9][0-9].*")
                   if p.suffix.lower() in (".src", ".dat") and p.name not in files)
    for p in stale:
        p.unlink()
    lines = len(job.poses) + 1
    summary = {"program": name, "files": sorted(files), "motion_lines": lines,
               "targets": len(job.poses), "motion": cfg.motion,
               "parts": sum(1 for k in files if "_P" in k
                                                         and k.endswith(".src")),
               "bytes": sum(len(v) for v in files.values()),
               "findings": [f.to_dict() for f in findings],
               "status": job.status, "turn": job.turn,
               "krl_check": {"errors": 0, "warnings": sum(f.severity != "error"
                                                           for f in kc.findings),
                             "blocks": kc.blocks},
               "tool_frame_assumed": dict(zip("XYZABC", job.tool_frame)),
               "flange_distance_mm": robot.flange_distance_mm}
    if as_json:
        print_json(summary)
        return
    for f in findings:
        c.err.print(f"{f.severity}: line {f.line}: [{f.kind}] {f.message}", markup=False)
    c.out.print(f"$TOOL assumed: {{FRAME: {frame_text(job.tool_frame)}}} (TCP in KUKA's "
                f"FLANGE, flange {robot.flange_distance_mm:g} mm from the wrist): compare it "
                "with the measured tool", markup=False)
    c.out.print(f"wrote {len(files)} files to {folder or '.'}: {name}.src with "
                f"{len(job.poses):,} {'SPL' if cfg.motion == 'spline' else 'LIN'} targets "
                f"after PTP XSTART (S {job.status}, T "
                f"{job.turn}), {summary['parts']} parts, "
                f"{math.ceil(summary['bytes'] / 1024):,} kB")
