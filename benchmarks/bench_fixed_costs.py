"""The fixed costs of `robomill run` (issue 15): CPU seconds of the placement's process
forces, annealing and plot, of design (its whole computation, its zero-order lobes, its
plot), of the report and its figures, and of the start-up, on the sample jobs, each job in
its own process.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_fixed_costs.py [JOB ...]
        [--runs DIR] [--code DIR] [--repeat 5] [--best-of 3]

JOB: APT files (default: samples/apt/{stairway,pocket,fiveaxis}.apt). For each job a fresh
Python process runs, in-process and in this order, what `robomill run` runs for these
pieces: `robomill place JOB --plot` (timing the process forces
`mean_wrenches_along_path`, `placement.solve`, the plot `_plot_png` and the
`objective_map` inside it, and the energy of one annealing step on the optimisation's
poses, averaged over 500 steps), `robomill design JOB --plot --allow-chatter` on that
placement (timing the command, `design_job`, the zero-order lobes `directional_lobes`
inside it and `_lobes_png`), then `build_report` of the job's run folder twice ("cold":
the first report in a process that has drawn the plots before it, as in `run`; "warm": the
second). The run folders are DIR/<job name> (--runs, default /tmp/bench_fixed_costs): made
with `robomill -q run JOB -o DIR/<name> --allow-chatter` when missing (minutes: it
simulates), reused otherwise. Start-up: the CPU time (user + system) of `robomill --help`
and of a process that imports what `run` imports before its first stage computes (numpy,
numba, scipy, matplotlib's Figure and Agg canvas, Pinocchio, rich, the stages' modules),
best of --repeat.

``--code DIR`` times the code unpacked in DIR instead of this checkout (`git archive COMMIT
robomill cli | tar -x -C DIR`, then `ln -s cli DIR/robomill_cli`; DIR goes first on
PYTHONPATH): the "before" figures. ``--best-of K`` runs each job's worker K times and
keeps each figure's smallest (a shared machine's load only adds). The numba kernels are
loaded from their cache (or compiled) by a first call before any clock starts. All times
are CPU seconds
(`time.process_time`, or the children's rusage), which a shared machine's load disturbs far
less than wall time. Prints a table and one JSON line per job.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# the children's working directory: `python -m` and `-c` put it first on sys.path, where
# this checkout's robomill/ would shadow --code's
NEUTRAL = tempfile.gettempdir()
SAMPLES = [REPO / "samples" / "apt" / f"{n}.apt" for n in ("stairway", "pocket", "fiveaxis")]

# what `robomill run` imports before its first stage computes (the start-up figure)
RUN_IMPORTS = ("import numpy, numba, scipy.linalg, rich.console, pinocchio; "
               "import matplotlib.figure, matplotlib.backends.backend_agg; "
               "import robomill_cli.main, robomill_cli.run, robomill_cli.place, "
               "robomill_cli.design, robomill_cli.simulate; "
               "import robomill.place.placement, robomill.process, robomill.design, "
               "robomill.simulate, robomill.compensate, robomill.krl, robomill.report.report")


def _env(code: str | None) -> dict:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    if code:
        env["PYTHONPATH"] = os.pathsep.join([code, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def _child_cpu(cmd: list[str], env: dict) -> float:
    """CPU seconds (user + system) of a child process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, env=env, cwd=NEUTRAL, stdout=subprocess.DEVNULL, check=True)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _worker(job: Path, run_dir: Path) -> dict:
    """In this process: place (with the plot), design (with the plot), two reports."""
    import numpy as np

    import robomill

    import robomill.place as place_pkg
    import robomill_cli.design as cli_design
    import robomill_cli.place as cli_place
    from robomill.place import placement as pl
    from robomill.report import build_report
    from robomill_cli.main import main

    cpu: dict[str, float] = {}
    seen: dict = {}

    def timed(name, f):
        def g(*a, **k):
            c = time.process_time()
            try:
                return f(*a, **k)
            finally:
                cpu[name] = cpu.get(name, 0.0) + time.process_time() - c
        return g

    solve = pl.solve

    def solve_warm(problem, **k):
        # load the kernels before the clock (a first evaluation), keep the problem
        seen["problem"] = problem
        problem.evaluate(problem.v_from_default())
        return timed("place_solve_s", solve)(problem, **k)

    pl.solve = solve_warm
    pl.objective_map = timed("objective_map_s", pl.objective_map)
    place_pkg.__dict__["objective_map"] = pl.objective_map
    cli_place._plot_png = timed("place_plot_s", cli_place._plot_png)
    cli_design._lobes_png = timed("lobes_plot_s", cli_design._lobes_png)
    # the process forces of place, design's whole computation and its zero-order lobes
    import robomill.design as design_pkg
    import robomill.process as process_pkg
    from robomill.design import design as design_mod
    from robomill.process import process as process_mod
    process_pkg.__dict__["mean_wrenches_along_path"] = timed(
        "place_forces_s", process_mod.mean_wrenches_along_path)
    design_pkg.__dict__["design_job"] = timed("design_job_s", design_mod.design_job)
    design_mod.directional_lobes = timed("design_lobes_s", design_mod.directional_lobes)

    out = {"job": job.name, "code": str(Path(robomill.__file__).parent.parent)}
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        c = time.process_time()
        main.main(["-q", "place", str(job), "-o", str(t / "placement.json"), "--plot",
                   str(t / "placement.png")], standalone_mode=False)
        cpu["place_command_s"] = time.process_time() - c
        c = time.process_time()
        main.main(["-q", "design", str(job), "--placement", str(t / "placement.json"), "-o",
                   str(t / "design.json"), "--plot", str(t / "lobes.png"), "--allow-chatter"],
                  standalone_mode=False)
        cpu["design_command_s"] = time.process_time() - c
    p = seen["problem"]
    v = p.v_from_default()
    energy = (getattr(p, "objective_violation", None)
              or (lambda w, st: p.evaluate(w, st)))
    energy(v, p.options.statuses[0])
    n = 500
    c = time.process_time()
    for i in range(n):
        energy(v + np.array([0.1 * i, 0.0, 0.0, 0.0, 0.0]), p.options.statuses[0])
    cpu["energy_us"] = 1e6 * (time.process_time() - c) / n
    out["optimisation_poses"] = len(p.poses)
    for k in ("cold", "warm"):
        c = time.process_time()
        html = build_report(run_dir, apt_file=job)
        cpu[f"report_{k}_s"] = time.process_time() - c
    out["report_bytes"] = len(html)
    out.update({k: round(v, 3) for k, v in cpu.items()})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("jobs", nargs="*", type=Path, default=SAMPLES)
    ap.add_argument("--runs", type=Path, default=Path("/tmp/bench_fixed_costs"))
    ap.add_argument("--code", default=None)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--best-of", type=int, default=1,
                    help="worker processes per job; each figure is the smallest of them")
    ap.add_argument("--worker", nargs=2, metavar=("JOB", "RUN_DIR"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(_worker(Path(args.worker[0]), Path(args.worker[1]))))
        return
    env = _env(args.code)
    py = [sys.executable]
    startup = {
        "help_s": min(_child_cpu(py + ["-m", "robomill_cli.main", "--help"], env)
                      for _ in range(args.repeat)),
        "run_imports_s": min(_child_cpu(py + ["-c", RUN_IMPORTS], env)
                             for _ in range(args.repeat)),
    }
    print(json.dumps({"startup": {k: round(v, 3) for k, v in startup.items()},
                      "code": args.code or "this checkout", "load": os.getloadavg()}))
    rows = []
    for job in args.jobs:
        job = job.resolve()
        run_dir = args.runs / job.stem
        if not (run_dir / "report.html").exists():
            print(f"making the run folder {run_dir} (robomill run)", file=sys.stderr)
            subprocess.run(py + ["-m", "robomill_cli.main", "-q", "run", str(job), "-o",
                                 str(run_dir), "--allow-chatter"], env=_env(None), cwd=REPO,
                           check=True, stdout=subprocess.DEVNULL)
        row: dict = {}
        for _ in range(max(1, args.best_of)):
            r = subprocess.run(py + [__file__, "--worker", str(job), str(run_dir)], env=env,
                               cwd=NEUTRAL, check=True, capture_output=True, text=True)
            one = json.loads(r.stdout.strip().splitlines()[-1])
            row = one if not row else {k: (min(v, row[k]) if isinstance(v, float) else v)
                                       for k, v in one.items()}
        print(json.dumps(row))
        rows.append(row)
    cols = ("place_command_s", "place_forces_s", "place_solve_s", "energy_us", "place_plot_s",
            "objective_map_s", "design_command_s", "design_job_s", "design_lobes_s",
            "lobes_plot_s", "report_cold_s", "report_warm_s")
    print("| job | " + " | ".join(cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for r in rows:
        print(f"| {r['job']} | " + " | ".join(f"{r.get(c, float('nan')):.3g}" for c in cols)
              + " |")
    print(f"start-up: `robomill --help` {startup['help_s']:.2f} s, run's imports "
          f"{startup['run_imports_s']:.2f} s CPU (best of {args.repeat})")


if __name__ == "__main__":
    main()
