"""``robomill compensate``: mirror the simulated deflection into the path (eq. 11), iterate,
check every compensated pose, write compensation.npz."""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import resources

import click
import numpy as np

from robomill.artefacts import check_outputs, read_npz, sha256_bytes, sha256_file, write_npz
from robomill.compensate import (DEFAULT_STEP_MM, SafetyLimits, compensate, path_from_arrays,
    resample)
from robomill.errors import ArtefactError, InputError, UnsafeJobError
from robomill.krl import KrlConfig
from robomill.robot import DEFAULT_ROBOT_RESOURCE, build_robot

from .common import (EXIT_CODES_HELP, check_finite_arrays, force_option, get_ctx,
                     handle_errors, json_option, print_json)

COMPENSATION_VERSION = 1

UNITS = {
    "path_s_mm": "mm", "tcp_comp_mm": "mm, workpiece frame", "tcp_ideal_mm": "mm, workpiece frame",
    "rot_comp_rad": "rad, rotation vector, workpiece axes",
    "workpiece_R_tool_comp": "rotation matrix", "workpiece_R_tool_ideal": "rotation matrix",
    "tool_axis": "unit vector, workpiece frame", "residual_mm": "mm, workpiece axes",
    "residual_rot_rad": "rad, rotation vector, workpiece axes", "axes_deg": "deg, KUKA A1..A6",
    "deflection_mm": "mm, workpiece axes", "deflection_rot_rad": "rad, workpiece axes",
    "force_mean_N": "N, workpiece axes", "moment_mean_Nmm": "N*mm about the TCP, workpiece axes",
    "feed_mm_min": "mm/min", "spindle_rpm": "1/min",
    "world_T_workpiece": "4x4, mm", "kuka_flange_T_tool": "4x4, mm",
    "vel_mm_s": "mm/s (rapids at rapid_mm_s)",
}


def robot_digest(robot_file: str | None) -> str:
    """sha256 of the robot description file (the packaged one when none is given)."""
    if robot_file is None:
        data = resources.files("robomill.data").joinpath(DEFAULT_ROBOT_RESOURCE).read_bytes()
        return sha256_bytes(data)
    return sha256_file(robot_file)


def tool_length_of(art, override: float | None) -> float | None:
    if override is not None:
        if not (math.isfinite(override) and override >= 0):
            raise click.BadParameter(f"{override} must be >= 0", param_hint="--tool-length")
        return override
    from robomill.artefacts import check_number

    for where, field in ((art.data, "payload.tool_length_mm"),
                         (art.options, "options.tool_length_mm")):
        v = where.get("tool_length_mm")
        if v is not None:
            return check_number(v, file=art.path, field=field, minimum=0.0, maximum=5000.0)
    return None


def _check_speeds(path, source: str) -> None:
    """The feeds and speeds that reach KRL, checked where the simulation is read: a feed
    sample's ``feed_mm_min`` finite and > 0, every ``spindle_rpm`` finite and >= 0
    (exit 2 naming the field, the sample and its APT line)."""
    from robomill.toolpath import KIND_FEED

    feed = np.asarray(path.feed_mm_min, dtype=np.float64)
    rpm = np.asarray(path.spindle_rpm, dtype=np.float64)
    is_feed = np.asarray(path.kind) == KIND_FEED
    for name, bad, want in (
            ("feed_mm_min", is_feed & ~(np.isfinite(feed) & (feed > 0)),
             "a feed > 0 mm/min on every feed sample"),
            ("spindle_rpm", ~(np.isfinite(rpm) & (rpm >= 0)), "a speed >= 0 1/min")):
        if bad.any():
            i = int(np.argmax(bad))
            v = feed[i] if name == "feed_mm_min" else rpm[i]
            raise InputError(f"array {name} is {v:g} at sample {i} (APT line "
                             f"{int(path.line[i])})", file=source, expected=want)


@click.command("compensate", epilog=EXIT_CODES_HELP)
@click.argument("simulation", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="The compensation.npz to write.")
@click.option("--iterations", type=click.IntRange(0, 50), default=3, show_default=True,
              help="Corrections after eq. 11 with the compliance at the compensated pose "
                   "(0: the paper's single step).")
@click.option("--tol-mm", type=click.FloatRange(min=0.0, min_open=True), default=0.001,
              show_default=True, help="Stop iterating when the command changes by less (mm).")
@click.option("--step-mm", type=click.FloatRange(min=0.01), default=DEFAULT_STEP_MM,
              show_default=True, help="Distance of the LIN targets along the path (mm); the "
                                      "simulation's samples are resampled if it differs.")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False), default=None,
              help="Robot description TOML (default: the packaged KR 240 R2500).")
@click.option("--tool-length", "tool_length_mm", type=float, default=None,
              help="Tool length (mm) of the robot model; default: the one the simulation "
                   "records, else the robot's default.")
@click.option("--rapid-m-s", type=click.FloatRange(min=0.0, min_open=True),
              default=KrlConfig().rapid_vel_m_s, show_default=True,
              help="Path speed of rapid moves for the joint-speed check (m/s).")
@force_option
@json_option
@handle_errors
def command(simulation: str, output: str, iterations: int, tol_mm: float, step_mm: float,
            robot_file: str | None, tool_length_mm: float | None, rapid_m_s: float,
            force: bool, as_json: bool) -> None:
    """Compensate the deflection of SIMULATION (a simulation.npz) and check the result.

    Reads SIMULATION and the robot description; writes OUTPUT (compensation.npz: the
    compensated poses every --step-mm, the predicted residual per sample and per iteration,
    the axis angles with status and turn, findings; docs/artefacts.md). Every compensated
    pose is checked (reachable, joint limits with margin, singularities, status changes,
    joint speeds at the programmed feed); if any finding is an error nothing is written
    and the exit code is 1 with every finding listed. Prints the residual per iteration
    (or, with --json, one JSON object).
    """
    c = get_ctx()
    check_outputs({"-o": output}, {"SIMULATION": simulation, "--robot": robot_file})
    from robomill.simulate import read_simulation
    art = read_simulation(simulation, force=force)
    robot_sha = robot_digest(robot_file)
    sim_robot = (art.inputs.get("robot") or {}).get("sha256", robot_digest(None))
    if sim_robot != robot_sha and not force:
        raise ArtefactError(
            "stale artefact: it was simulated with another robot description "
            f"(sha256 {sim_robot[:12]}…, the one given now is {robot_sha[:12]}…); pass the "
            "same --robot or --force", file=simulation)
    L = tool_length_of(art, tool_length_mm)
    robot = build_robot(robot_file, L)
    # a NaN or infinity in simulate's arrays is simulate's defect (exit 70), not bad input
    check_finite_arrays(art.arrays, stage="simulate", artefact=simulation,
                        found_by="compensate")
    path = path_from_arrays(art.arrays, robot, source=simulation)
    # the path holds what compensate reads: the rest of simulation.npz (C(q), the world
    # copies, the per-revolution rows: ~0.7 kB a sample) is not kept through it
    art = replace(art, arrays={})
    _check_speeds(path, simulation)
    path = resample(path, step_mm)
    limits = SafetyLimits()
    res = compensate(robot, path, iterations=iterations, tol_mm=tol_mm, limits=limits,
                     rapid_mm_s=1000.0 * rapid_m_s)
    notes = []
    if L is None:
        notes.append(f"the simulation records no tool length; used the robot's default "
                     f"{robot.tool_length_mm:g} mm")
    if res.errors:
        raise UnsafeJobError(
            f"{simulation}: {len(res.errors)} of {len(res.findings)} findings are errors; "
            "nothing written", list(res.findings))
    sim_sha = sha256_file(simulation)
    inputs = {"simulation": sim_sha, "robot": robot_sha}
    for k, v in sorted(art.inputs.items()):
        if k != "simulation" and isinstance(v, dict) and "sha256" in v and k not in inputs:
            inputs[k] = v["sha256"]  # the APT file (and the rest) the simulation records
    if "apt" not in inputs:
        raise InputError("the simulation records no input 'apt' (the APT file's sha256)",
                         file=simulation)
    p = res.path
    arrays = {
        "path_s_mm": p.s_mm, "tcp_comp_mm": res.tcp_comp_mm, "rot_comp_rad": res.rot_comp_rad,
        "workpiece_R_tool_comp": res.workpiece_R_tool_comp,
        "workpiece_R_tool_ideal": p.workpiece_R_tool, "tcp_ideal_mm": p.position_mm,
        "tool_axis": p.tool_axis, "residual_mm": res.residual_mm,
        "residual_rot_rad": res.residual_rot_rad, "axes_deg": np.degrees(res.axes_rad),
        "status": res.status.astype(np.int64), "turn": res.turn.astype(np.int64),
        "deflection_mm": p.deflection_mm, "deflection_rot_rad": p.deflection_rot_rad,
        "force_mean_N": p.force_N, "moment_mean_Nmm": p.moment, "feed_mm_min": p.feed_mm_min,
        "spindle_rpm": p.spindle_rpm,
        "kind": p.kind.astype(np.int8), "line": p.line.astype(np.int64),
        "move_index": p.move.astype(np.int64), "world_T_workpiece": p.world_T_workpiece,
        "kuka_flange_T_tool": robot.kuka_flange_T_tool(), "vel_mm_s": res.vel_mm_s,
    }
    payload = {
        "findings": [f.to_dict() for f in res.findings],
        "iterations": [h.to_dict() for h in res.iterations],
        "converged": res.converged,
        "tool_rotation_deg": art.data.get("tool_rotation_deg"),
        "tool_length_mm": robot.tool_length_mm,
        "robot": robot.description.name,
        "axes_max_speed_deg_s": np.degrees(robot.description.axes_max_speed_rad_s),
        "limits": limits.to_dict(),
        "spindle_dir": int(art.data.get("spindle_dir", 1)),
        "coolant": bool(art.data.get("coolant", True)),
        "notes": notes,
        "max_deflection_mm": float(np.linalg.norm(p.deflection_mm, axis=1).max()),
        "max_residual_mm": float(np.linalg.norm(res.residual_mm, axis=1).max()),
    }
    options = {"iterations": iterations, "tol_mm": tol_mm, "step_mm": step_mm,
               "rapid_m_s": rapid_m_s, "tool_length_mm": robot.tool_length_mm,
               "force": force}
    write_npz(output, "compensation", COMPENSATION_VERSION, arrays, payload=payload,
              inputs=inputs, options=options, units=UNITS)
    summary = {"output": output, "samples": len(p), "iterations": payload["iterations"],
               "converged": res.converged, "max_deflection_mm": payload["max_deflection_mm"],
               "max_residual_mm": payload["max_residual_mm"],
               "findings": payload["findings"], "notes": notes}
    if as_json:
        print_json(summary)
        return
    c.out.print(f"{len(p):,} poses every {step_mm:g} mm; max deflection "
                f"{payload['max_deflection_mm']:.4f} mm")
    for h in res.iterations:
        c.out.print(f"iteration {h.iteration}: predicted residual max {h.max_residual_mm:.3e} "
                    f"mm (rms {h.rms_residual_mm:.3e} mm, rotation "
                    f"{math.degrees(h.max_residual_rot_rad):.3e} deg), command changed by "
                    f"{h.max_change_mm:.3e} mm")
    for f in res.findings:
        c.err.print(f"{f.severity}: line {f.line}: [{f.kind}] {f.message}", markup=False)
    for n in notes:
        c.err.print(f"note: {n}", markup=False)
    c.out.print(f"wrote {output}")
