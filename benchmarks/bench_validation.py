"""Benchmark of `robomill run`'s nominal validation alone (issue 15: "fewer or cheaper
validation passes"): `nominal_check` on a finished run's artefacts, as `run` calls it (the
job's own simulation as pass 1), with the CPU seconds of its parts.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_validation.py JOB.apt OUT
        [--reps 3]

OUT: the folder of `robomill run JOB.apt -o OUT` (placement.json, compensation.npz; `run
--no-validate` makes them too). Runs the check ``--reps`` times in this process (the first
also loads numba's cached kernels) and prints one JSON line per run: CPU and wall seconds
of the whole check, of each pass-2 simulation (its phases: engagement = voxel removal and
maps, time_loop = forces and dynamics) and of the walls' stocks (`machined_stock`), the
load average. For the "before" figures run it with the older code first on the path:
``PYTHONPATH=DIR`` where DIR holds `git archive COMMIT | tar -x -C DIR; ln -s cli
DIR/robomill_cli`.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("apt")
    ap.add_argument("out", type=Path)
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args()

    import robomill
    import robomill.simulate.simulation as S
    import robomill.simulate.validation as V
    from robomill.apt import read_apt
    from robomill.artefacts import read_npz, sha256_file
    from robomill.process import coefficients_for
    from robomill.robot import build_robot
    from robomill.simulate import NOMINAL_ARRAYS, SimulationOptions, nominal_check
    from robomill_cli.simulate import _placement

    parts: dict = {}

    def timed_simulate(*args, **kw):
        t = time.process_time()
        r = simulate(*args, **kw)
        parts.setdefault("pass2", []).append(
            {"cpu_s": round(time.process_time() - t, 3),
             **{k: round(v, 3) for k, v in r.cpu_timings_s.items()}})
        return r

    def timed_stock(*args, **kw):
        t = time.process_time()
        g = machined_stock(*args, **kw)
        parts["walls_cpu_s"] = round(parts.get("walls_cpu_s", 0.0)
                                     + time.process_time() - t, 3)
        return g

    simulate, machined_stock = S.simulate, V.machined_stock
    S.simulate, V.machined_stock = timed_simulate, timed_stock
    tp = read_apt(a.apt)
    placement, L = _placement(a.out / "placement.json", sha256_file(a.apt), True)
    robot = build_robot(None, L)
    coeffs = coefficients_for(tp, None)
    comp = read_npz(a.out / "compensation.npz", "compensation", 1).arrays
    comp = {k: comp[k] for k in NOMINAL_ARRAYS}
    opts = SimulationOptions(voxel_mm=0.1, steps_per_rev=360, dynamics=True)
    for rep in range(a.reps):
        parts.clear()
        w, t = time.perf_counter(), time.process_time()
        nominal_check(tp, comp, placement, robot, coeffs, opts, model_pass=True)
        print(json.dumps({"job": Path(a.apt).name, "rep": rep, "code": str(Path(
            robomill.__file__).parent.parent), "cpu_s": round(time.process_time() - t, 3),
            "wall_s": round(time.perf_counter() - w, 3), **parts,
            "load_average_1min": os.getloadavg()[0]}), flush=True)


if __name__ == "__main__":
    main()
