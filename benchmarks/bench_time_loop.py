"""Benchmark of the simulation's time loop alone (``robomill/simulate/_kernels.run_chunk``):
the flute segments classified every ``block`` time steps (the simulation's 16) against the
plain per-step engagement test (``block=0``), on the same chunks of a real run.

Simulates the job once (bench_simulate.py's fixed placement, the default options) and
keeps copies of the loop's inputs and state for some chunks of 256 volume steps; then runs
each chunk with every block size in turn, ``--reps`` times, and takes per chunk the fastest
run of each (the variants alternate chunk by chunk, so a change of the machine's load hits
all of them alike). Checks that every output and state array equals the plain test's
(np.array_equal) and prints microseconds per force time step and the ratios as JSON.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_time_loop.py
    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_time_loop.py --apt samples/apt/pocket.apt
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_simulate import fixed_placement  # noqa: E402
from robomill.apt.reader import read_apt  # noqa: E402
from robomill.robot.model import build_robot  # noqa: E402
from robomill.simulate import _kernels as SK  # noqa: E402
from robomill.simulate.simulation import SimulationOptions, simulate  # noqa: E402

# run_chunk's positional arrays that it writes (its state and outputs)
WRITTEN = ("hist", "state_i", "state_f", "eta", "deta", "tw", "tv", "out_force", "out_moment",
           "out_phi", "out_u")
FIRST_WRITTEN = 29  # index of ``hist`` in run_chunk's positional arguments


def capture(apt: str, which: set[int]) -> tuple[list, int]:
    """Simulate ``apt``; return deep copies of run_chunk's (args, kwargs) for the chunks in
    ``which`` (0-based call order) and the number of calls."""
    real = SK.run_chunk
    calls: list = []
    count = [0]

    def spy(*a, **k):
        if count[0] in which:
            calls.append((copy.deepcopy(a), copy.deepcopy(k)))
        count[0] += 1
        return real(*a, **k)

    SK.run_chunk = spy
    try:
        simulate(read_apt(apt), fixed_placement(), build_robot(), options=SimulationOptions())
    finally:
        SK.run_chunk = real
    return calls, count[0]


def outputs(a: tuple, k: dict) -> list:
    return list(a[FIRST_WRITTEN:FIRST_WRITTEN + len(WRITTEN)]) + [
        k["n_capped"], k["surf_h"], k["surf_t"]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--apt", default=str(REPO / "samples" / "apt" / "stairway.apt"))
    ap.add_argument("--chunks", default="0.15,0.35,0.6,0.85",
                    help="the chunks to time, as fractions of the run's chunks")
    ap.add_argument("--blocks", default="0,16,32", help="block sizes; the first is the reference")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    _, n_calls = capture(args.apt, set())  # also warms the numba caches
    fr = [float(x) for x in args.chunks.split(",")]
    which = {min(n_calls - 1, int(f * n_calls)) for f in fr}
    calls, _ = capture(args.apt, which)
    blocks = [int(b) for b in args.blocks.split(",")]
    best = {b: [np.inf] * len(calls) for b in blocks}
    for r in range(args.reps + 1):  # the first round compiles and checks
        for ci, (a, k) in enumerate(calls):
            ref = None
            for b in blocks:
                a2, k2 = copy.deepcopy(a), copy.deepcopy(k)
                k2["block"] = b
                t0 = time.perf_counter()
                SK.run_chunk(*a2, **k2)
                dt = time.perf_counter() - t0
                if r:
                    best[b][ci] = min(best[b][ci], dt)
                else:
                    out = outputs(a2, k2)
                    if ref is None:
                        ref = out
                    elif not all(np.array_equal(x, y) for x, y in zip(ref, out)):
                        raise SystemExit(f"block {b}: chunk {ci} differs from block {blocks[0]}")
    steps = sum(int(a[2].sum()) for a, _ in calls)
    us = {b: sum(best[b]) / steps * 1e6 for b in blocks}
    print(json.dumps({
        "apt": Path(args.apt).name, "chunks": sorted(which), "of_chunks": n_calls,
        "force_steps": steps, "reps": args.reps,
        "us_per_step": {str(b): round(us[b], 3) for b in blocks},
        "ratio_to_first": {str(b): round(us[b] / us[blocks[0]], 3) for b in blocks},
        "identical_outputs": True,
        "load_average_1min": os.getloadavg()[0],
    }, indent=1))


if __name__ == "__main__":
    main()
