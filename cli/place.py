"""``robomill place JOB.apt -o placement.json``: where to clamp the workpiece."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import click

from .common import EXIT_CODES_HELP, get_ctx, handle_errors, json_option, print_json


def _plot_png(problem, result, grid: int) -> bytes:
    import numpy as np
    from matplotlib.patches import Patch

    from robomill.place import objective_map
    from robomill.report import legend_below, margin_figure, png_bytes

    m = objective_map(problem, result.v, result.status, grid, grid)
    x, y, f = m["x_mm"], m["y_mm"], m["mean_deflection_mm"]
    # fixed margins (robomill.report.margin_figure): the colorbar's labels on the right,
    # the legend below (measured), a two-line-wide title above
    fig = margin_figure(7.0, 7.0, dpi=110, left=0.85, right=1.0, top=0.4)
    ax = fig.subplots()
    feas = np.where(m["unreachable"] | m["infeasible"], np.nan, f)
    dx, dy = (x[1] - x[0]) / 2 if len(x) > 1 else 1, (y[1] - y[0]) / 2 if len(y) > 1 else 1
    ext = (x[0] - dx, x[-1] + dx, y[0] - dy, y[-1] + dy)
    im = ax.imshow(feas, origin="lower", extent=ext, aspect="equal", cmap="viridis")
    fig.colorbar(im, ax=ax, label="mean |dp| (mm)", fraction=0.05, pad=0.03)
    over = np.zeros(f.shape + (4,))
    over[m["unreachable"]] = (0.35, 0.35, 0.35, 1.0)
    over[m["infeasible"]] = (0.85, 0.55, 0.55, 1.0)
    ax.imshow(over, origin="lower", extent=ext, aspect="equal")
    ch = result.v
    ax.plot([ch[0]], [ch[1]], marker="*", ms=16, color="#ffffff", mec="#000000",
            label=f"chosen ({result.chosen.objective_mm:.3f} mm)")
    d = result.default.v
    lab = (f"default x, y (at its own z, gamma: {result.default.objective_mm:.3f} mm)"
           if math.isfinite(result.default.objective_mm) else "default (unreachable)")
    ax.plot([d[0]], [d[1]], marker="o", ms=9, color="#ff8c00", mec="#000000", label=lab)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=(0.35, 0.35, 0.35), label="unreachable"),
                Patch(color=(0.85, 0.55, 0.55), label="infeasible (limits, singularity, "
                                                      "collision, workspace)")]
    ax.set_xlabel("stock centre x (mm, world)")
    ax.set_ylabel("stock centre y (mm, world)")
    ax.set_title(f"objective at z = {ch[2]:.0f} mm, gamma = {math.degrees(ch[3]):.1f} deg, "
                 f"tool rotation = {math.degrees(ch[4]):.1f} deg, status {result.status}",
                 fontsize=9, y=1.0)
    legend_below(fig, ncol=2, fontsize=7, handles=handles)
    return png_bytes(fig)


VOXELS_PER_DIAMETER = 250.0
"""Placement's default voxel edge: 0.1 mm (the paper's, on its 12 mm cutter) or the largest
cutter's diameter / 250, whichever is larger (docs/placement.md): the removal costs the
removed volume over the voxel's volume, so with the edge tied to the cutter the cost per
mm of path stays bounded; 1/250 of the diameter still resolves 0.46 deg of the cutter's
circumference (the maps' bins are 1 deg)."""


def placement_voxel_mm(tp) -> float:
    from robomill.stock import DEFAULT_VOXEL_MM

    d = max((t.diameter_mm for t in tp.tools), default=0.0)
    return max(DEFAULT_VOXEL_MM, d / VOXELS_PER_DIAMETER)


WRENCH_STEPPING = "samples"
"""Placement's process wrenches: volume steps that end at the 10 mm samples (and every move
end; a turning move also every half voxel of its cutting points' rotation), one engagement
map per sample (robomill.process.steps_at_samples; docs/placement.md)."""


@dataclass(frozen=True)
class PlaceOutcome:
    """What :func:`place_job` made: the library's result, the placement.json bytes (not yet
    written) and its payload, and the timings (s)."""

    problem: Any
    result: Any
    payload: dict
    data: bytes
    forces_s: float
    solve_s: float


def place_job(apt_file: str, options: Any, *, voxel_mm: float | None = None,
              material: str | None = None, cell_file: str | None = None,
              robot_file: str | None = None, tool_length_mm: float | None = None,
              progress: Callable[[str, int, int], None] | None = None,
              outputs: dict | None = None) -> PlaceOutcome:
    """The place stage from files to the bytes of placement.json (``robomill run`` calls
    this too): read the APT, robot and cell, refuse a job that cannot fit
    (:func:`robomill.place.placement.check_fits`), compute the process wrenches
    (robomill.process, volume steps ending at the placement's samples),
    :func:`robomill.place.placement.build_problem` and ``solve``. ``progress(phase, done,
    total)`` is called as the stock is machined ("process forces") and as the annealing
    goes ("annealing"). ``outputs`` (what -> path) are checked against every input
    (:func:`robomill.artefacts.check_outputs`) once the APT file is read, before any work.
    Raises UnsafeJobError / InputError like the command."""
    import numpy as np

    from robomill.place import placement as pl
    from robomill.apt import read_apt
    from robomill.artefacts import check_outputs, json_artefact_bytes, sha256_bytes, sha256_file
    from robomill.cell import load_cell
    from robomill.process import mean_wrenches_along_path
    from robomill.robot import DEFAULT_ROBOT_RESOURCE, build_robot
    from robomill.toolpath import KIND_FEED

    t0 = time.perf_counter()
    apt_sha = sha256_file(apt_file)
    tp = read_apt(apt_file)
    from .common import check_tools, job_inputs

    check_tools(tp, apt_file)
    if outputs:
        check_outputs(outputs, job_inputs(apt_file, tp, material)
                      | {"--cell": cell_file, "--robot": robot_file})
    robot = build_robot(robot_file, tool_length_mm)
    cell = load_cell(cell_file)
    vox = placement_voxel_mm(tp) if voxel_mm is None else voxel_mm
    wrench_info: dict = {}

    pl.check_fits(robot, cell, tp)  # before the forces: a job that cannot fit ends here

    def wrenches(samples):
        mw = mean_wrenches_along_path(
            tp, samples, voxel_mm=vox, material=material, base_dir=Path(apt_file).parent,
            stepping=WRENCH_STEPPING,
            progress=None if progress is None else (
                lambda d, n: progress("process forces", d, n)))
        fn = np.linalg.norm(mw.force_N, axis=1)
        wrench_info.update({
            "source": "robomill.process.mean_wrenches_along_path",
            "voxel_mm": vox, "stepping": WRENCH_STEPPING, "cutting_samples": int(mw.cutting.sum()),
            "mean_force_N": float(fn[mw.cutting].mean()) if mw.cutting.any() else 0.0,
            "max_force_N": float(fn.max()) if len(fn) else 0.0,
            "warnings": list(mw.warnings)})
        if (tp.kind == KIND_FEED).any() and not mw.cutting.any():
            wrench_info["warnings"].append(
                "no sample cuts (the program gives no spindle speed, or the tool meets no "
                "stock): the process forces are zero, so the placement is only feasible, "
                "not optimised for deflection")
        return mw.wrench

    problem = pl.build_problem(robot, cell, tp, wrenches, options)
    t1 = time.perf_counter()
    result = pl.solve(problem, progress=None if progress is None else (
        lambda d, n: progress("annealing", d, n)))
    t2 = time.perf_counter()
    payload = result.payload()
    payload["forces"] = wrench_info
    data_dir = resources.files("robomill.data")
    cell_sha = (sha256_bytes(data_dir.joinpath("cell_kr240.toml").read_bytes())
                if cell_file is None else sha256_file(cell_file))
    robot_sha = (sha256_bytes(data_dir.joinpath(DEFAULT_ROBOT_RESOURCE).read_bytes())
                 if robot_file is None else sha256_file(robot_file))
    opts = dict(options.to_dict(), voxel_mm=vox, material=material,
                tool_length_mm=robot.tool_length_mm,
                cell=cell_file is not None, robot=robot_file is not None)
    data = json_artefact_bytes(pl.SCHEMA_KIND, pl.SCHEMA_VERSION, payload,
                               inputs={"apt": apt_sha, "cell": cell_sha, "robot": robot_sha},
                               options=opts, units=pl.UNITS)
    return PlaceOutcome(problem, result, payload, data, t1 - t0, t2 - t1)



@click.command("place", epilog=EXIT_CODES_HELP)
@click.argument("apt_file", metavar="JOB.apt", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="placement.json to write.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the annealing (the same seed gives the same bytes).")
@click.option("--starts", type=click.IntRange(min=1), default=8, show_default=True,
              help="Annealing starts, shared over the KUKA statuses 2 and 6 (each share "
                   "starts from the cell's default placement first).")
@click.option("--iterations", type=click.IntRange(min=10), default=1200, show_default=True,
              help="Annealing evaluations per start.")
@click.option("--polish", type=click.IntRange(min=0), default=300, show_default=True,
              help="Compass-search evaluations per start after the annealing (at most).")
@click.option("--step-mm", type=click.FloatRange(min=0.1), default=10.0, show_default=True,
              help="Sampling of the path for the optimisation, mm.")
@click.option("--fine-step-mm", type=click.FloatRange(min=0.05, max=1.0), default=1.0,
              show_default=True, help="Sampling of the final check, mm.")
@click.option("--limit-margin-deg", type=click.FloatRange(min=0.0), default=5.0,
              show_default=True, help="Margin to every joint limit.")
@click.option("--wrist-margin-deg", type=click.FloatRange(min=0.0), default=10.0,
              show_default=True, help="Smallest |A5| (wrist singularity).")
@click.option("--elbow-margin-deg", type=click.FloatRange(min=0.0), default=10.0,
              show_default=True, help="Smallest distance of A3 from the stretched arm.")
@click.option("--shoulder-margin-mm", type=click.FloatRange(min=0.0), default=300.0,
              show_default=True, help="Smallest distance of the wrist centre from A1.")
@click.option("--fixed-tool-rotation", is_flag=True,
              help="Keep the spindle's rotation about the tool axis at the cell default's "
                   "instead of optimising it.")
@click.option("--voxel-mm", "voxel_mm_old", type=click.FloatRange(min=0.01), default=None,
              hidden=True, help="The former name of --voxel.")
@click.option("--voxel", "voxel_mm", type=click.FloatRange(min=0.01), default=None,
              help="Voxel edge of the stock for the process forces (default: 0.1 mm, or "
                   "the largest cutter's diameter / 250 if larger).")
@click.option("--material", default=None,
              help="Material name (default: the APT's `$$ robomill material`).")
@click.option("--cell", "cell_file", type=click.Path(dir_okay=False), default=None,
              help="Cell description TOML (default: the built-in KR240 cell).")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False), default=None,
              help="Robot description TOML (default: the built-in KR 240 R2500).")
@click.option("--tool-length", "tool_length_mm", type=click.FloatRange(min=0.0),
              default=None, help="TCP distance from the spindle nose, mm (default: the "
                                 "robot file's).")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False), default=None,
              help="Write the objective map (x-y at the chosen z, gamma and tool rotation; "
                   "unreachable and infeasible regions marked) as a PNG.")
@json_option
@handle_errors
def command(apt_file: str, output: str, seed: int, starts: int, iterations: int,
            polish: int, step_mm: float, fine_step_mm: float, limit_margin_deg: float,
            wrist_margin_deg: float, elbow_margin_deg: float, shoulder_margin_mm: float,
            fixed_tool_rotation: bool, voxel_mm_old: float | None, voxel_mm: float | None,
            material: str | None,
            cell_file: str | None, robot_file: str | None, tool_length_mm: float | None,
            plot_file: str | None, as_json: bool) -> None:
    """Place the workpiece of JOB.apt where the robot deflects least.

    Reads JOB.apt (its `$$ robomill stock box` annotations, cutter and material), the robot
    (--robot) and the cell (--cell). Computes the mean process wrench every --step-mm along
    the path (machining the stock; robomill.process), anneals x, y, z, the rotation about
    Z0 and the spindle's rotation about the tool axis under the constraints (reach, joint
    limits, singularities, continuity, collision, workspace box), and checks the result
    every --fine-step-mm on every move.

    Before anything is computed, refuses (exit 1, with the reason) a job whose stock cannot
    fit the workspace box at any rotation or whose path is longer than the arm's reach.
    Shows the progress of the forces and the annealing on a terminal (nothing with -q).

    Writes placement.json (-o; atomically, nothing on failure) and with --plot a PNG; with
    --json a summary on stdout. Exits 1 when no feasible placement exists (with the first
    offending move's APT line), 2 on bad input.
    """
    from robomill.place import placement as pl
    from robomill.artefacts import atomic_write_files

    c = get_ctx()
    if voxel_mm_old is not None:
        if voxel_mm is not None and voxel_mm != voxel_mm_old:
            raise click.UsageError("--voxel and its former name --voxel-mm disagree")
        voxel_mm = voxel_mm_old
    outputs = {"-o": output, "--plot": plot_file}
    opts = pl.PlacementOptions(
        step_mm=step_mm, fine_step_mm=fine_step_mm, limit_margin_deg=limit_margin_deg,
        wrist_margin_deg=wrist_margin_deg, elbow_margin_deg=elbow_margin_deg,
        shoulder_margin_mm=shoulder_margin_mm,
        optimise_tool_rotation=not fixed_tool_rotation, starts=starts,
        iterations=iterations, polish=polish, seed=seed)
    if c.interactive:
        from rich.progress import Progress
        with Progress(console=c.err, transient=True) as prog:
            tasks: dict[str, Any] = {}

            def show(phase: str, done: int, n: int) -> None:
                if phase not in tasks:
                    tasks[phase] = prog.add_task(phase, total=n)
                prog.update(tasks[phase], completed=done, total=n)

            out = place_job(apt_file, opts, voxel_mm=voxel_mm, material=material,
                            cell_file=cell_file, robot_file=robot_file,
                            tool_length_mm=tool_length_mm, progress=show, outputs=outputs)
    else:
        out = place_job(apt_file, opts, voxel_mm=voxel_mm, material=material,
                        cell_file=cell_file, robot_file=robot_file,
                        tool_length_mm=tool_length_mm, outputs=outputs)
    result, payload = out.result, out.payload
    t_forces, t_solve = out.forces_s, out.solve_s
    png = _plot_png(out.problem, result, 40) if plot_file else None
    atomic_write_files({output: out.data} | ({plot_file: png} if png is not None else {}))
    evals = result.anneal.evaluations
    summary = {
        "output": output, "x_mm": payload["x_mm"], "y_mm": payload["y_mm"],
        "z_mm": payload["z_mm"], "gamma_deg": payload["gamma_deg"],
        "tool_rotation_deg": payload["tool_rotation_deg"], "status": result.status,
        "mean_deflection_mm": payload["mean_deflection_mm"],
        "max_deflection_mm": payload["max_deflection_mm"],
        "default_mean_deflection_mm": payload["default_mean_deflection_mm"],
        "default_max_deflection_mm": payload["default_max_deflection_mm"],
        "gain_percent": payload["gain_percent"], "evaluations": evals,
        "forces_s": t_forces, "anneal_s": t_solve,
        "evaluations_per_s": evals / t_solve if t_solve > 0 else None,
    }
    summary["warnings"] = list(payload["forces"].get("warnings", []))
    if as_json:
        print_json(summary)
        return
    if c.quiet:
        return
    for w in summary["warnings"]:
        c.err.print(f"warning: {w}", markup=False)
    dm = payload["default_mean_deflection_mm"]
    c.out.print(
        f"placement: stock centre ({result.v[0]:.1f}, {result.v[1]:.1f}) mm, bottom "
        f"z {result.v[2]:.1f} mm, gamma {payload['gamma_deg']:.2f} deg, tool rotation "
        f"{payload['tool_rotation_deg']:.2f} deg, status {result.status:03b}", markup=False)
    c.out.print(
        f"mean deflection {payload['mean_deflection_mm']:.4f} mm (max "
        f"{payload['max_deflection_mm']:.4f}); default placement "
        + (f"{dm:.4f} mm (max {payload['default_max_deflection_mm']:.4f})"
           if dm is not None else "not reachable")
        + (f"; gain {payload['gain_percent']:.1f} %" if payload["gain_percent"] is not None
           else ""), markup=False)
    c.out.print(f"{evals} evaluations in {t_solve:.1f} s ({summary['evaluations_per_s']:.0f}/s)"
                f", forces {t_forces:.1f} s; wrote {output}"
                + (f" and {plot_file}" if plot_file else ""), markup=False)
