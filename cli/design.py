"""``robomill design``: spindle speed, axial depth and radial immersion from the robot's
stiffness and the stability lobes along the placed toolpath."""

from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from .simulate import _placement
from .common import (EXIT_CODES_HELP, force_option, get_ctx, handle_errors, json_option,
                     print_json)

DESIGN_VERSION = 1


def _lobes_png(result) -> bytes:
    from robomill.report import margin_figure, png_bytes
    fig = margin_figure(8.0, 4.5, left=0.75, right=0.25, top=0.4, bottom=0.55)
    ax = fig.subplots()
    for c in result.cases:
        for k, lb in enumerate(c.lobes):
            a = np.where(np.isfinite(lb.a_lim_mm), lb.a_lim_mm, np.nan)
            ax.plot(lb.rpm, a, lw=1.0, label=f"{c.direction_deg:.0f} deg, line {c.lines[k]}")
    ax.plot([result.spindle_rpm], [result.ap_max_mm], "k*", ms=12,
            label=f"chosen: {result.spindle_rpm:.0f} 1/min, a_p <= {result.ap_max_mm:.2f} mm")
    ax.axhline(result.b_cr_min_mm, color="#b3261e", ls="--", lw=0.8,
               label=f"b_cr,min = {result.b_cr_min_mm:.2f} mm")
    ax.set_xlabel("spindle speed (1/min)")
    ax.set_ylabel("critical axial depth (mm)")
    ax.set_title("stability lobes by feed direction and pose", y=1.0)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return png_bytes(fig)


@click.command("design", epilog=EXIT_CODES_HELP)
@click.argument("apt_file", metavar="JOB.apt", type=click.Path(dir_okay=False))
@click.option("--placement", "placement_file", required=True,
              type=click.Path(dir_okay=False), help="placement.json from `robomill place`.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="design.json to write.")
@click.option("--frf", "frf_file", type=click.Path(dir_okay=False), default=None,
              help="A measured FRF (CSV, 2x2 in world x, y with the tool along Z) or a modal "
                   "TOML (modes in the workpiece frame) instead of the simulated one.")
@click.option("--tool-frf", "tool_frf_file", type=click.Path(dir_okay=False), default=None,
              help="Spindle-holder-tool FRF coupled onto the robot model's at every pose "
                   "(receptance coupling; a CSV or modal TOML, docs/design.md). Without it "
                   "only the robot's modes are modelled. Not with --frf.")
@click.option("--allow-chatter", is_flag=True,
              help="Write the design even where a move's depth exceeds the critical depth "
                   "(the findings become warnings; exit 0).")
@click.option("--material", default=None, help="Material name or file (default: the APT's "
              "`$$ robomill material`, else EN AW-2007).")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False), default=None)
@click.option("--tool-length", "tool_length_mm", type=float, default=None,
              help="Tool length in mm (default: the placement's).")
@click.option("--voxel", "voxel_mm", type=float, default=0.25, show_default=True,
              help="Voxel edge of the engagement model, mm.")
@click.option("--rpm-min", type=float, default=None,
              help="Lowest spindle speed to consider (default: programmed -20 %).")
@click.option("--rpm-max", type=float, default=None,
              help="Highest spindle speed to consider (default: programmed +20 %).")
@click.option("--safety", type=click.FloatRange(0.05, 1.0), default=0.8, show_default=True,
              help="a_p,max = safety x b_cr,min.")
@click.option("--bin-deg", type=float, default=10.0, show_default=True,
              help="Width of the feed-direction bins, degrees.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False), default=None,
              help="Write the lobes with the chosen point as PNG.")
@click.option("--emit-apt", "emit_apt", type=click.Path(dir_okay=False), default=None,
              help="Write a designed roughing path for the job's `$$ robomill target pocket` "
                   "as APT (the tool by the smallest inner radius, a_p and a_e designed).")
@force_option
@json_option
@handle_errors
def command(apt_file, placement_file, output, frf_file, tool_frf_file, allow_chatter, material, robot_file,
            tool_length_mm, voxel_mm, rpm_min, rpm_max, safety, bin_deg, plot_file, emit_apt,
            force, as_json) -> None:
    """Design the cut: spindle speed, axial depth bound and radial immersion by direction.

    Reads JOB.apt (with its stock annotation), placement.json (refused if made from another
    APT file, unless --force), the robot model (or --robot) and the material. Computes the
    feed-direction occupancy of the path, the stability lobes (Altintas-Budak, simulated TCP
    FRF or --frf) at the poses where each direction occurs, the speed with the largest
    common critical depth inside the speed range, a_p,max = safety x b_cr,min, the stability
    reserve of every cutting move, and the a_e per direction that turns the mean force
    towards the stiff direction. Writes design.json (and --plot PNG; with --emit-apt the
    roughing path of the job's pocket target, compared in design.json's "pocket" with a
    uniform a_e = D/2). Exits 1 when a move's stability reserve is below 1, unless
    --allow-chatter.
    """
    from robomill.apt import read_apt
    from robomill.artefacts import check_outputs, json_artefact_bytes, sha256_file
    from robomill.design import DesignOptions, design_job
    from robomill.errors import InputError, UnsafeJobError
    from robomill.cutting import get_material
    from robomill.robot import build_robot

    from .common import check_tools, job_inputs

    apt_sha = sha256_file(apt_file)
    tp = read_apt(apt_file)
    check_tools(tp, apt_file)
    check_outputs({"-o": output, "--plot": plot_file, "--emit-apt": emit_apt},
                  job_inputs(apt_file, tp, material)
                  | {"--placement": placement_file, "--frf": frf_file, "--robot": robot_file,
                     "--tool-frf": tool_frf_file})
    placement, L_pl = _placement(placement_file, apt_sha, force)
    W = placement.base_T_workpiece()  # the robot model's frame: its base
    spin = math.radians(placement.tool_rotation_deg)
    if tool_length_mm is not None and not (math.isfinite(tool_length_mm) and tool_length_mm >= 0):
        raise click.BadParameter(f"{tool_length_mm} must be >= 0", param_hint="--tool-length")
    L = tool_length_mm if tool_length_mm is not None else L_pl
    robot = build_robot(robot_file, L)
    name = material or tp.material
    mat = (get_material(None, name) if name and Path(name).is_file() else get_material(name))
    measured = None
    if frf_file is not None:
        from robomill.robot import read_frf_csv, read_modal_toml
        if not Path(frf_file).is_file():
            raise InputError("no such file", file=frf_file)
        measured = (read_modal_toml(frf_file) if frf_file.lower().endswith(".toml")
                    else read_frf_csv(frf_file))
    tool = None
    if tool_frf_file is not None:
        if frf_file is not None:
            raise click.UsageError("--tool-frf couples the spindle and tool onto the robot "
                                   "model's FRF; a measured --frf already contains them: "
                                   "give one of the two")
        from robomill.cutting import read_tool_frf
        if not Path(tool_frf_file).is_file():
            raise InputError("no such file", file=tool_frf_file)
        tool = read_tool_frf(tool_frf_file)
    opts = DesignOptions(voxel_mm=voxel_mm, rpm_min=rpm_min, rpm_max=rpm_max, safety=safety,
                         bin_deg=bin_deg)
    try:
        res = design_job(tp, W, spin, robot, mat, opts, Path(apt_file).parent, measured, tool)
    except ValueError as e:
        raise InputError(str(e), file=apt_file) from None
    if res.findings and not allow_chatter:
        raise UnsafeJobError(f"{apt_file}: predicted chatter in {len(res.findings)} move(s) "
                             f"at {res.spindle_rpm:.0f} 1/min (use --allow-chatter to write "
                             "the design anyway)", res.findings)
    payload = {
        "spindle_rpm": res.spindle_rpm, "programmed_rpm": res.programmed_rpm,
        "feed_per_tooth_mm": res.feed_per_tooth_mm, "feed_mm_min": res.feed_mm_min,
        "feed_scale": res.feed_scale, "ap_max_mm": res.ap_max_mm,
        "b_cr_min_mm": res.b_cr_min_mm, "rpm_range": list(res.rpm_range),
        "ae_by_direction": res.ae_by_direction, "occupancy": res.occupancy.to_dict(),
        "stability_reserve": list(res.stability_reserve),
        "lobes": [{"direction_deg": c.direction_deg, "ae_mm": c.ae_mm, "down": c.down,
                   "method": c.method,
                   "path_length_mm": c.length_mm, "b_cr_mm": c.b_cr_mm,
                   "b_cr_band_mm": list(c.b_cr_band_mm),
                   "poses": [{"line": ln, "axes_deg": list(ax), "a_lim_min_mm": lb.a_lim_min_mm,
                              "a_lim_mm": lb.a_lim_mm}
                             for ln, ax, lb in zip(c.lines, c.axes_deg, c.lobes)],
                   "rpm": c.lobes[0].rpm} for c in res.cases],
        "findings": [f.to_dict() | {"severity": "warning"} for f in res.findings],
        "warnings": list(res.warnings), "flutes": res.flutes, "diameter_mm": res.diameter_mm,
        "material": res.material, "kt_N_per_mm2": res.kt_N_per_mm2, "kr": res.kr,
        "lobe_model": "3-D lobes, directional factor of the flute-segment model with the "
                      "axial row: zero-order at a_e/D >= 0.2, semi-discretisation below "
                      "(per direction: lobes[].method; docs/design.md)",
        "structure": res.structure,
        "damping_ratio": res.damping_ratio, "damping_band": list(res.damping_band),
        "b_cr_min_band_mm": list(res.b_cr_min_band_mm),
        "damping_warning": res.damping_warning,
    }
    files = {}
    if emit_apt:
        from robomill.design import design_pocket
        if not tp.targets:
            raise InputError("--emit-apt needs a pocket target in the job", file=apt_file,
                             expected="$$ robomill target pocket xmin,ymin,zmin,xmax,ymax,zmax,"
                                      "corner_radius")
        pocket = design_pocket(tp.targets[0], tp, W, spin, robot, mat, res.spindle_rpm,
                               res.feed_per_tooth_mm,
                               DesignOptions(voxel_mm=voxel_mm, safety=safety))
        payload["pocket"] = pocket.summary
        files[emit_apt] = pocket.apt_text.encode("ascii")
    inputs = {"apt": apt_sha, "placement": sha256_file(placement_file)}
    if frf_file:
        inputs["frf"] = sha256_file(frf_file)
    if tool_frf_file:
        inputs["tool_frf"] = sha256_file(tool_frf_file)
    if robot_file:
        inputs["robot"] = sha256_file(robot_file)
    options = {"voxel_mm": voxel_mm, "rpm_min": rpm_min, "rpm_max": rpm_max, "safety": safety,
               "bin_deg": bin_deg, "allow_chatter": allow_chatter, "material": mat.name,
               "tool_length_mm": robot.tool_length_mm}
    units = {"spindle_rpm": "1/min", "feed_mm_min": "mm/min", "feed_per_tooth_mm": "mm",
             "ap_max_mm": "mm", "b_cr_min_mm": "mm", "b_cr_min_band_mm": "mm per damping ratio "
             "of damping_band (empty: a measured FRF)", "ae_by_direction": "deg (world XY) -> mm",
             "occupancy": "deg, mm of feed path", "kt_N_per_mm2": "N/mm^2",
             "lobes": "a_lim_mm in mm (null: stable at any depth) on rpm in 1/min"}
    data = json_artefact_bytes("design", DESIGN_VERSION, payload, inputs=inputs,
                               options=options, units=units)
    files[output] = data
    if plot_file:
        files[plot_file] = _lobes_png(res)
    from robomill.artefacts import atomic_write_files
    atomic_write_files(files)
    c = get_ctx()
    if res.damping_warning and not c.quiet and not as_json:
        c.err.print(f"robomill design: warning: {res.damping_warning}")
    summary = {"spindle_rpm": res.spindle_rpm, "feed_mm_min": res.feed_mm_min,
               "ap_max_mm": res.ap_max_mm, "b_cr_min_mm": res.b_cr_min_mm,
               "ae_by_direction": res.ae_by_direction, "findings": len(res.findings),
               "output": output, "pocket": payload.get("pocket"),
               "damping_warning": res.damping_warning}
    if as_json:
        print_json(summary)
    else:
        c.out.print(f"design: {res.spindle_rpm:.0f} 1/min (programmed {res.programmed_rpm:.0f}), "
                    f"feed {res.feed_mm_min:.1f} mm/min (f_z {res.feed_per_tooth_mm:.4f} mm), "
                    f"a_p <= {res.ap_max_mm:.2f} mm (b_cr,min {res.b_cr_min_mm:.2f} mm)")
        for f in res.findings:
            c.out.print(f"  warning: line {f.line}: {f.message}")
        if "pocket" in payload:
            pk = payload["pocket"]
            c.out.print(f"pocket: tool {pk['tool']}, a_p {pk['ap_mm']:.2f} mm, a_e "
                        f"{pk['ae_mm']:.2f} mm along workpiece {pk['raster']}: mean deflection "
                        f"{pk['designed']['mean_deflection_mm']:.4f} mm in "
                        f"{pk['designed']['machining_time_s']:.1f} s (uniform a_e D/2: "
                        f"{pk['uniform_half_diameter']['mean_deflection_mm']:.4f} mm in "
                        f"{pk['uniform_half_diameter']['machining_time_s']:.1f} s); wrote {emit_apt}")
        c.out.print(f"wrote {output}")
