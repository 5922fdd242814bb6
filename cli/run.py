"""``robomill run``: all five stages on built-in defaults, every artefact into one folder."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import click

from .common import (EXIT_CODES_HELP, get_ctx, handle_errors, json_option, print_json,
                     release_memory)


def program_name(apt_file: str) -> str:
    """A KRL name from the APT file's stem: upper case, other characters as ``_``, a
    leading digit prefixed, at most 20 characters (room for part suffixes ``_Pnn``)."""
    stem = re.sub(r"[^A-Za-z0-9_]", "_", Path(apt_file).stem).upper() or "JOB"
    if stem[0].isdigit():
        stem = "J" + stem
    return stem[:20]


@click.command("run", epilog=EXIT_CODES_HELP)
@click.argument("apt_file", metavar="JOB.apt", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "out_dir", required=True,
              type=click.Path(file_okay=False), help="Folder for every artefact.")
@click.option("--name", default=None, help="KRL program name (default: from JOB.apt).")
@click.option("--seed", type=int, default=0, show_default=True, help="Placement seed.")
@click.option("--starts", type=click.IntRange(min=1), default=8, show_default=True,
              help="Placement annealing starts.")
@click.option("--allow-chatter", is_flag=True, help="Go on where design predicts chatter.")
@click.option("--allow-worse", is_flag=True,
              help="Write the program even where the nominal validation finds a cut "
                   "machined worse with compensation than without, or its simulation "
                   "running away (a warning instead of exit 1).")
@click.option("--robot", "robot_file", type=click.Path(dir_okay=False), default=None)
@click.option("--cell", "cell_file", type=click.Path(dir_okay=False), default=None)
@click.option("--tool-length", "tool_length_mm", type=float, default=None)
@click.option("--material", default=None)
@click.option("--frf", "frf_file", type=click.Path(dir_okay=False), default=None,
              help="A measured FRF for design (CSV or modal TOML).")
@click.option("--rpm-min", type=float, default=None,
              help="design: lowest spindle speed to consider (default: programmed -20 %).")
@click.option("--rpm-max", type=float, default=None,
              help="design: highest spindle speed (default: programmed +20 %); "
                   "--rpm-min = --rpm-max keeps that one speed.")
@click.option("--tool-frf", "tool_frf_file", type=click.Path(dir_okay=False), default=None,
              help="A spindle-holder-tool FRF for design, coupled onto the robot model's "
                   "(robomill design --tool-frf).")
@click.option("--iterations", type=click.IntRange(0, 50), default=3, show_default=True,
              help="Compensation iterations.")
@click.option("--voxel", "voxel_mm", type=float, default=0.1, show_default=True,
              help="Voxel edge of the simulation, mm.")
@click.option("--steps-per-rev", type=click.IntRange(min=4), default=360, show_default=True)
@click.option("--no-dynamics", is_flag=True, help="Static deflection only.")
@click.option("--time-series", "time_series", is_flag=True,
              help="Also write simulation_series.npz: every force time step of the "
                   "simulation (robomill simulate --time-series).")
@click.option("--krl-config", type=click.Path(dir_okay=False), default=None,
              help="Cell KRL snippets (TOML) for emit-krl.")
@click.option("--validate/--no-validate", default=True, show_default=True,
              help="Re-simulate the compensated program in full on the nominal model: the "
                   "predicted error after compensation (validation.json).")
@click.option("--robustness", "robustness_n", type=click.IntRange(min=0), default=0,
              show_default=True,
              help="Also machine the ideal and the compensated program on N true robots "
                   "and materials that differ from the model (stiffnesses, coefficients, "
                   "masses, damping, flange distance, kinematics, lost motion: "
                   "docs/validation.md), N at each --error-levels.")
@click.option("--robustness-seed", type=int, default=0, show_default=True)
@click.option("--error-levels", default="1", show_default=True, metavar="S1,S2,...",
              help="Sizes of the model error of the robustness trials, as multiples of "
                   "the documented level 1 (e.g. 0,0.5,1,2: the gain-versus-model-error "
                   "curve in validation.json and the report).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Run the robustness trials on a local Dask cluster of this many worker "
                   "processes (default: one per core; 1: in this process, no cluster).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Send the robustness trials to the existing Dask cluster at ADDRESS "
                   "(e.g. tcp://host:8786) instead; the results are the same.")
@click.option("--report/--no-report", "with_report", default=True, show_default=True,
              help="Write OUT/report.html (robomill report) at the end.")
@click.option("--force", is_flag=True, help="Accept stale artefacts in the folder.")
@json_option
@handle_errors
@click.pass_context
def command(ctx, apt_file, out_dir, name, seed, starts, allow_chatter, robot_file, cell_file,
            tool_length_mm, material, frf_file, iterations, voxel_mm, steps_per_rev,
            no_dynamics, time_series, krl_config, validate, robustness_n, robustness_seed,
            error_levels, workers, scheduler, with_report, force, as_json, rpm_min,
            rpm_max, tool_frf_file=None, allow_worse=False) -> None:
    """Run place, design, simulate, compensate and emit-krl on JOB.apt.

    Reads JOB.apt (and the files its annotations name), the built-in robot, cell and
    material (or --robot, --cell, --material). Writes into OUT: placement.json
    (+ placement.png), design.json (+ lobes.png), simulation.npz (+ simulation.json,
    stock.png), compensation.npz, NAME.src and NAME.dat (and parts), validation.json (the
    compensated program re-simulated on the nominal model and, with --robustness N, on N
    perturbed robots and materials), run.json, a summary of the figures, and report.html (one
    self-contained page, `robomill report`). Stops at the first stage that fails, with that stage's exit code: 1
    when the job is not safe to run (unreachable, collision, predicted chatter, ...), 2 for
    bad input.
    """
    from robomill.artefacts import check_outputs
    from robomill.errors import InputError, RobomillIOError

    from .common import job_inputs

    levels = _levels(error_levels)
    out = Path(out_dir)
    name = name or program_name(apt_file)
    f = {k: str(out / v) for k, v in {
        "placement": "placement.json", "placement_png": "placement.png",
        "design": "design.json", "lobes_png": "lobes.png", "simulation": "simulation.npz",
        "stock_png": "stock.png", "compensation": "compensation.npz",
        "src": f"{name}.src"}.items()}
    written = list(f.values()) + [str(out / n) for n in (
        "simulation.json", f"{name}.dat", "validation.json", "run.json", "report.html")]
    written += [str(p) for p in out.glob(f"{name}_P*")] if out.is_dir() else []
    if out.exists() and not out.is_dir():
        raise InputError("the output folder is a file", file=out_dir)
    # every file the run writes is checked against the files it is given, before any work
    # (each stage checks its own outputs against the APT's STL stock too, as it reads it)
    check_outputs({f"OUT/{Path(p).name}": p for p in written},
                  job_inputs(apt_file, None, material)
                  | {"--robot": robot_file, "--cell": cell_file, "--frf": frf_file,
                     "--krl-config": krl_config, "--tool-frf": tool_frf_file})
    if tool_frf_file is not None:  # a bad spindle-tool file before any work
        from .lobes import _tool_frf
        if frf_file is not None:
            raise click.UsageError("give --frf (a measured TCP FRF, spindle and tool "
                                   "included) or --tool-frf, not both")
        _tool_frf(tool_frf_file)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RobomillIOError(f"{out_dir}: cannot create the output folder: "
                              f"{e.strerror or e}") from None
    try:
        _run_stages(ctx, out, name, f, apt_file, seed, starts, allow_chatter, robot_file,
                    cell_file, tool_length_mm, material, frf_file, iterations, voxel_mm,
                    steps_per_rev, no_dynamics, krl_config, validate, robustness_n,
                    robustness_seed, levels, workers, scheduler, with_report, force,
                    as_json, time_series, rpm_min=rpm_min, rpm_max=rpm_max,
                    tool_frf_file=tool_frf_file, allow_worse=allow_worse)
    except BaseException:
        if created:  # a failed run leaves no empty folder it made
            _remove_empty_folders(out)
        raise


def _remove_empty_folders(out: Path) -> None:
    """Remove ``out`` and the parents ``run`` created for it, while they are empty."""
    import os

    p = out
    while True:
        try:
            os.rmdir(p)
        except OSError:
            return
        if p.parent == p or p.parent.exists() and any(p.parent.iterdir()):
            return
        p = p.parent


def _run_stages(ctx, out, name, f, apt_file, seed, starts, allow_chatter, robot_file,
                cell_file, tool_length_mm, material, frf_file, iterations, voxel_mm,
                steps_per_rev, no_dynamics, krl_config, validate, robustness_n,
                robustness_seed, levels, workers, scheduler, with_report, force,
                as_json, time_series=False, rpm_min=None, rpm_max=None,
                tool_frf_file=None, allow_worse=False) -> None:
    from robomill_cli.main import main as root

    c = get_ctx()
    sink = io.StringIO()

    def stage(cmd_name: str, **kw):
        cmd = root.commands[cmd_name]
        if c.interactive and not as_json:
            c.err.print(f"[bold]robomill {cmd_name}[/bold]")
        quiet = contextlib.redirect_stdout(sink) if as_json else contextlib.nullcontext()
        with quiet:
            ctx.invoke(cmd, **kw)
        release_memory()  # what the stage freed leaves the resident set before the next

    common = {"robot_file": robot_file}
    stage("place", apt_file=apt_file, output=f["placement"], seed=seed, starts=starts,
          cell_file=cell_file, tool_length_mm=tool_length_mm, material=material,
          plot_file=f["placement_png"], **common)
    stage("design", apt_file=apt_file, placement_file=f["placement"], output=f["design"],
          frf_file=frf_file, tool_frf_file=tool_frf_file, allow_chatter=allow_chatter,
          material=material, plot_file=f["lobes_png"], force=force, rpm_min=rpm_min,
          rpm_max=rpm_max, **common)
    stage("simulate", apt_file=apt_file, placement_file=f["placement"],
          design_file=f["design"], output=f["simulation"], voxel_mm=voxel_mm,
          steps_per_rev=steps_per_rev, no_dynamics=no_dynamics, material=material,
          time_series=time_series, png_file=f["stock_png"], force=force, **common)
    stage("compensate", simulation=f["simulation"], output=f["compensation"],
          iterations=iterations, force=force, **common)

    # the validation before the program: a compensation that machines a cut worse than
    # none writes no program (exit 1) unless --allow-worse
    worse = []
    if validate or robustness_n:
        validation, worse = _validate(c, apt_file, out, f, robot_file, material, voxel_mm,
                                      steps_per_rev, no_dynamics, robustness_n,
                                      robustness_seed, as_json, workers, scheduler, levels)
        release_memory()
        from robomill.artefacts import sha256_file, write_json
        write_json(out / "validation.json", "validation", 1, validation,
                   inputs={"apt": sha256_file(apt_file),
                           "compensation": sha256_file(f["compensation"])},
                   options={"robustness": robustness_n, "robustness_seed": robustness_seed,
                            "error_levels": list(levels), "voxel_mm": voxel_mm,
                            "steps_per_rev": steps_per_rev, "dynamics": not no_dynamics},
                   units={"*_mm": "mm, workpiece frame"})
    if worse and not allow_worse:
        from robomill.errors import UnsafeJobError
        n_worse = sum(w.kind == "compensation-worse" for w in worse)
        what = (f"the compensation machines {n_worse} cut(s) worse than no compensation"
                if n_worse else "its simulation runs away")
        raise UnsafeJobError(
            f"{apt_file}: {what} in the nominal validation (OUT/validation.json); no "
            "program written (a mirrored deflection does not correct a cut that vibrates: "
            "lower a_p or choose another speed; --allow-worse writes it anyway)", worse)
    for w in worse:
        if not as_json:
            where = "" if w.line is None else f"line {w.line}: "
            c.err.print(f"warning: {where}{w.message}", markup=False)
    stage("emit-krl", compensation=f["compensation"], output=f["src"],
          krl_config=krl_config, cell_file=cell_file, apt_file=apt_file, force=force,
          **common)
    summary = run_summary(out, name)
    if worse:
        summary["validation"]["findings"] = [w.to_dict() for w in worse]
    from robomill.artefacts import atomic_write_bytes, dumps_json
    atomic_write_bytes(out / "run.json", dumps_json(summary))
    if with_report:
        from robomill.report import build_report
        atomic_write_bytes(out / "report.html",
                           build_report(out, apt_file=apt_file, robot_file=robot_file))
        summary["report"] = "report.html"
    if as_json:
        print_json(summary)
        return
    from rich.table import Table
    t = Table(title=f"robomill run {Path(apt_file).name}", show_header=False)
    t.add_column("what")
    t.add_column("result")
    p, d, s, k = summary["placement"], summary["design"], summary["simulation"], summary["compensation"]
    t.add_row("placement", f"x {p['x_mm']:.1f}, y {p['y_mm']:.1f}, z {p['z_mm']:.1f} mm, "
              f"gamma {p['gamma_deg']:.2f} deg, tool rotation {p['tool_rotation_deg']:.2f} deg")
    t.add_row("mean deflection", f"{p['mean_deflection_mm']:.4f} mm (default placement "
              f"{p['default_mean_deflection_mm']:.4f} mm)")
    t.add_row("spindle, feed", f"{d['spindle_rpm']:.0f} 1/min, {d['feed_mm_min']:.1f} mm/min "
              f"(f_z {d['feed_per_tooth_mm']:.4f} mm)")
    t.add_row("axial depth", f"a_p <= {d['ap_max_mm']:.2f} mm (b_cr,min {d['b_cr_min_mm']:.2f} mm)")
    t.add_row("max deflection", f"{s['max_deflection_mm']:.4f} mm before compensation "
              f"(residual in the compensation's static model {k['max_residual_mm']:.4f} mm)")
    for cut in summary.get("validation", {}).get("cuts", []):
        t.add_row(f"cut {cut['cut']} (line {cut['first_line']})",
                  f"max error {cut['uncompensated_max_mm']:.4f} mm without, "
                  f"{cut['compensated_max_mm']:.4f} mm with compensation (nominal model, machined "
                  f"where the tool is); "
                  f"RMS {cut['uncompensated_rms_mm']:.4f} / {cut['compensated_rms_mm']:.4f} mm")
    rob = summary.get("robustness")
    if rob:
        for cut in rob["cuts"]:
            g = cut["gain_percent"]
            t.add_row(f"robustness, cut {cut['cut']}",
                      f"{rob['trials']} perturbed robots: max error with compensation "
                      f"{cut['compensated_max_mm']['median']:.4f} mm median "
                      f"(worst {cut['compensated_max_mm']['max']:.4f}); gain {g['min']:.0f}.."
                      f"{g['max']:.0f} %")
    t.add_row("program", ", ".join(summary["program_files"]))
    c.out.print(t)


def _levels(text: str) -> tuple[float, ...]:
    """--error-levels: non-negative, finite, distinct numbers, in the order given."""
    import math

    from robomill.errors import InputError
    try:
        levels = tuple(float(x) for x in text.split(","))
    except ValueError:
        levels = ()
    if (not levels or any(not math.isfinite(x) or x < 0 for x in levels)
            or len(set(levels)) != len(levels)):
        raise InputError(f"--error-levels {text!r} must be distinct numbers >= 0, "
                         "comma-separated", expected="e.g. 0,0.5,1,2")
    return levels


def _simulated_with(summary_path, opts) -> bool:
    """Whether the run's simulation (its summary, simulation.json) ran with ``opts`` (every
    :class:`robomill.simulate.SimulationOptions` field): then the compensation's deflection
    is the validation's first pass (:func:`robomill.simulate.nominal_check`'s
    ``model_pass``)."""
    from robomill.artefacts import read_json
    got = read_json(summary_path, "simulation_summary", 1).meta.get("options") or {}
    return all(k in got and got[k] == v for k, v in opts.to_dict().items())


def _trials(c, tp, comp, placement, robot, coeffs, opts, *, apt_file, f, robot_file,
            material, n, seed, workers, scheduler, as_json, levels=(1.0,),
            model_pass=False):
    """The robustness trials: in this process with --workers 1, else on a Dask cluster (a
    local one of --workers processes, or --scheduler's), each trial sent as plain data and
    the trials gathered in order, so the results are the same bytes either way."""
    from robomill.distribute import dask_client, map_in_order, map_local
    from robomill.errors import InputError
    from robomill.simulate import Trial, run_trial_spec, trial_specs

    shared, specs = trial_specs(apt_file, f["compensation"], robot_file,
                                tool_length_mm=robot.tool_length_mm, material=material,
                                placement=placement, options=opts, n=n, seed=seed,
                                levels=levels, model_pass=model_pass)
    n = len(specs)
    bar = None
    if c.interactive and not as_json:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
        bar = Progress(TextColumn("robustness trials"), BarColumn(), MofNCompleteColumn(),
                       console=c.err, transient=True)
    with bar or contextlib.nullcontext():
        task = bar.add_task("trials", total=n) if bar else None

        def progress(done, total):
            if bar:
                bar.update(task, completed=done)

        if workers == 1 and not scheduler:
            outcomes = map_local(run_trial_spec, specs, shared=shared, progress=progress)
        else:
            with dask_client(workers, scheduler) as client:
                outcomes = map_in_order(client, run_trial_spec, specs, shared=shared,
                                        name="trial", progress=progress)
    failed = [o for o in outcomes if not o.ok]
    if failed:
        raise InputError(f"robustness trial {failed[0].index} failed: {failed[0].error}"
                         + (f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""))
    return [Trial.from_dict(o.result) for o in outcomes]


@contextlib.contextmanager
def _validation_progress(c, as_json):
    """A progress bar for the nominal validation's simulations and machinings (on the
    terminal only; -q and --json silence it): yields the ``progress(what, done, total)``
    callback of :func:`robomill.simulate.nominal_check`, or None."""
    if not c.interactive or as_json:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    bar = Progress(TextColumn("validation: {task.fields[what]}"), BarColumn(),
                   TimeElapsedColumn(), console=c.err, transient=True)
    with bar:
        task = bar.add_task("validation", total=1.0, what="")

        def progress(what: str, done: float, total: float) -> None:
            bar.update(task, completed=done / total if total > 0 else 1.0, what=what)

        yield progress


def _validate(c, apt_file, out, f, robot_file, material, voxel_mm, steps_per_rev,
              no_dynamics, n, seed, as_json, workers=1, scheduler=None,
              levels=(1.0,)) -> tuple[dict, list]:
    """The nominal re-simulation of the compensated program and the robustness study, and
    the cuts it finds worse with compensation than without (findings)."""
    from robomill.apt import read_apt
    from robomill.artefacts import read_npz, sha256_file
    from robomill.process import coefficients_for
    from robomill.robot import build_robot
    from robomill.simulate import SimulationOptions
    from robomill.simulate import nominal_check, summarise, worse_cuts
    from robomill.simulate import NOMINAL_ARRAYS

    from .simulate import _placement

    if c.interactive and not as_json:
        c.err.print("[bold]validation[/bold]: the compensated program re-simulated"
                    + (f", and on {n} perturbed robots" if n else ""))
    tp = read_apt(apt_file)
    placement, L = _placement(f["placement"], sha256_file(apt_file), True)
    robot = build_robot(robot_file, L)
    coeffs = coefficients_for(tp, material)
    comp = read_npz(f["compensation"], "compensation", 1).arrays
    if not n:  # the nominal check alone: only its arrays held through its simulations
        comp = {k: comp[k] for k in NOMINAL_ARRAYS}
    opts = SimulationOptions(voxel_mm=voxel_mm, steps_per_rev=steps_per_rev,
                             dynamics=not no_dynamics)
    # the run's own simulation is the validation's first pass when it ran with these options
    model_pass = _simulated_with(Path(f["simulation"]).with_suffix(".json"), opts)
    runaway: list = []
    with _validation_progress(c, as_json) as progress:
        nominal, w_unc, w_com = nominal_check(tp, comp, placement, robot, coeffs, opts,
                                              progress=progress, model_pass=model_pass,
                                              findings_out=runaway)
    cuts = [{"cut": i + 1, "first_line": u.first_line, "length_mm": u.length_mm,
             "uncompensated_max_mm": u.max_mm, "uncompensated_rms_mm": u.rms_mm,
             "compensated_max_mm": k.max_mm, "compensated_rms_mm": k.rms_mm,
             "uncompensated": u.to_dict(), "compensated": k.to_dict()}
            for i, (u, k) in enumerate(zip(nominal.uncompensated, nominal.compensated))]
    for cut, wu, wc in zip(cuts, w_unc, w_com):
        cut["walls_uncompensated"] = wu.to_dict()
        cut["walls_compensated"] = wc.to_dict()
    worse = runaway + worse_cuts(nominal)
    result = {"nominal": {"cuts": cuts, "findings": [w.to_dict() for w in worse]}}
    if n:
        from robomill.simulate.model_error import ModelError, gain_curve
        trials = _trials(c, tp, comp, placement, robot, coeffs, opts, apt_file=apt_file, f=f,
                         robot_file=robot_file, material=material, n=n, seed=seed,
                         workers=workers, scheduler=scheduler, as_json=as_json,
                         levels=levels, model_pass=model_pass)
        main_level = 1.0 if 1.0 in levels else levels[0]
        result["robustness"] = {
            "model_error": ModelError().to_dict(), "level": main_level,
            "identified_stiffness": robot.description.stiffness_std_Nmm_per_rad is not None,
            "summary": summarise([t for t in trials if t.level == main_level]),
            "trials": [t.to_dict() for t in trials]}
        if len(levels) > 1:
            result["model_error_curve"] = gain_curve(
                [(lv, [t for t in trials if t.level == lv]) for lv in levels])
    return result, worse


def run_summary(out: Path, name: str) -> dict:
    """The figures of a finished run, from its artefacts."""
    from robomill.artefacts import read_json, read_npz
    pl = read_json(out / "placement.json", "placement", 1).data
    de = read_json(out / "design.json", "design", 1).data
    si = json.loads((out / "simulation.json").read_text())
    co = read_npz(out / "compensation.npz", "compensation", 1).data
    files = sorted(p.name for p in out.iterdir()
                   if p.suffix in (".src", ".dat") and p.stem.startswith(name))
    return {
        "placement": {k: pl.get(k) for k in (
            "x_mm", "y_mm", "z_mm", "gamma_deg", "tool_rotation_deg", "mean_deflection_mm",
            "max_deflection_mm", "default_mean_deflection_mm", "default_max_deflection_mm")},
        "design": {k: de.get(k) for k in ("spindle_rpm", "feed_mm_min", "feed_per_tooth_mm",
                                         "ap_max_mm", "b_cr_min_mm", "ae_by_direction")},
        "simulation": {k: si.get(k) for k in (
            "max_deflection_mm", "max_static_deflection_mm", "rms_deflection_mm",
            "max_vibration_mm", "peak_force_N", "machining_time_s", "removed_volume_mm3")},
        "compensation": {k: co.get(k) for k in ("max_deflection_mm", "max_residual_mm",
                                                "converged")},
        "program_files": files,
        **_validation_summary(out),
    }


def _validation_summary(out: Path) -> dict:
    from robomill.artefacts import read_json
    p = out / "validation.json"
    if not p.exists():
        return {}
    v = read_json(p, "validation", 1).data
    keep = ("cut", "first_line", "uncompensated_max_mm", "uncompensated_rms_mm",
            "compensated_max_mm", "compensated_rms_mm")
    res = {"validation": {"cuts": [{k: c[k] for k in keep} for c in v["nominal"]["cuts"]]}}
    if "robustness" in v:
        res["robustness"] = v["robustness"]["summary"]
    if "model_error_curve" in v:
        res["model_error_curve"] = v["model_error_curve"]
    return res
