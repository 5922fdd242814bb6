"""Benchmark of the whole pipeline and of the simulation on real jobs (issue 15): machining
time ÷ wall time (and ÷ CPU time) of `robomill run` and of `robomill simulate`, and their
peak resident memory, each in its own process under /usr/bin/time.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_run.py [JOB ...] [--corpus]
        [--long-minutes 60] [--out /tmp/bench_run] [--no-validate] [--simulate-only]

JOB: APT files (default: the three samples). ``--corpus`` adds jobs rebuilt from the APT
corpus (../shared/apt-corpus/, or $ROBOMILL_APT_CORPUS): every milling tool of every
SolidWorks file becomes its own job (robomill simulates one tool per program), its block of
the file after the file's header, with ``$$ robomill stock box`` made from the bounding box
of that tool's feed moves, and the stock's material; drilling tools (CYCLE) are left out.
The rebuilt files are written under --out, never into the repository. ``--long-minutes N``
adds benchmarks/long_job.py's contour of about N minutes of machining.

`run` is timed as `robomill -q run JOB -o OUT --allow-chatter` (all five stages, the nominal
validation and the report); `simulate` as `robomill -q simulate JOB --placement
OUT/placement.json --design OUT/design.json -o OUT/sim_bench.npz` on that run's placement
and design. Machining time: simulation.json's `machining_time_s` (the feed moves at the
design's feed). Prints one JSON line per job and command, with the machine's load average.

``--placement P.json --design D.json`` times `simulate` alone on that placement and design
(with --force: e.g. long_job.py's 60-minute contour on the placement of its 15-minute
version, the same block), skipping place and design. ``--code DIR`` times the code unpacked
in DIR instead of this checkout (`git archive COMMIT | tar -x -C DIR`, then
`ln -s cli DIR/robomill_cli`; it goes first on PYTHONPATH): the "before" figures.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CORPUS = Path(os.environ.get("ROBOMILL_APT_CORPUS", REPO.parent / "shared" / "apt-corpus"))
ROBOMILL = [sys.executable, "-m", "robomill_cli.main"]


def _timed(cmd: list[str], log: Path) -> dict:
    """Run ``cmd`` under /usr/bin/time -v: exit code, wall, user + system CPU, peak RSS."""
    t0 = time.perf_counter()
    with open(log, "w") as f:
        # from the log's folder, not the checkout: `python -m` puts the working folder first
        # on sys.path, which would import this checkout's robomill instead of --code's
        p = subprocess.run(["/usr/bin/time", "-v", *cmd], stdout=f, stderr=subprocess.STDOUT,
                           cwd=log.parent, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    wall = time.perf_counter() - t0
    text = log.read_text(errors="replace")

    def field(name: str) -> float:
        m = re.search(rf"{re.escape(name)}: ([0-9.]+)", text)
        return float(m.group(1)) if m else float("nan")

    return {"exit": p.returncode, "wall_s": wall,
            "cpu_s": field("User time (seconds)") + field("System time (seconds)"),
            "peak_rss_MB": field("Maximum resident set size (kbytes)") / 1024.0,
            "log": str(log)}


def corpus_jobs(out: Path) -> list[Path]:
    """One job per milling tool of each SolidWorks file of the corpus (see the module doc)."""
    sys.path.insert(0, str(REPO))
    from robomill.apt import parse_apt
    from robomill.toolpath import KIND_FEED
    jobs = []
    for src in sorted(CORPUS.glob("solidworks-*.apt")):
        lines = src.read_text(errors="replace").splitlines()
        cut = [i for i, ln in enumerate(lines) if ln.upper().startswith("CUTTER/")]
        if not cut:
            continue
        # a tool's block: from the INSERT naming it (the line before CUTTER) to the next one
        starts = [i - 1 if i > 0 and lines[i - 1].upper().startswith("INSERT/") else i
                  for i in cut]
        header = [ln for ln in lines[:starts[0]]]
        ends = starts[1:] + [len(lines)]
        for n, (a, b) in enumerate(zip(starts, ends)):
            block = lines[a:b]
            if any(ln.upper().startswith("CYCLE/") for ln in block):
                continue  # drilling
            if not any(ln.upper().startswith("SPINDL/") for ln in block):
                continue
            body = header + block
            if not body[-1].upper().startswith("FINI"):
                body = body + ["END", "FINI"]
            try:
                tp = parse_apt("\n".join(body) + "\n", source=f"{src.name}#{n}")
            except Exception as e:  # noqa: BLE001 - a block the reader refuses is skipped
                print(json.dumps({"skipped": f"{src.name} tool {n}", "why": str(e)[:200]}))
                continue
            feed = tp.kind == KIND_FEED
            if feed.sum() < 2:
                continue
            lo = tp.position_mm[feed].min(axis=0)
            hi = tp.position_mm[feed].max(axis=0)
            if not (hi[2] > lo[2] and (hi[:2] > lo[:2]).all()):
                continue  # no volume to cut
            stock = (f"$$ robomill stock box {lo[0]:.3f},{lo[1]:.3f},{lo[2]:.3f},"
                     f"{hi[0]:.3f},{hi[1]:.3f},{hi[2]:.3f}")
            p = out / f"{src.stem}-tool{n}.apt"
            p.write_text("\n".join([body[0], stock, "$$ robomill material EN-AW-2007"]
                                   + body[1:]) + "\n")
            jobs.append(p)
    return jobs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("jobs", nargs="*")
    ap.add_argument("--corpus", action="store_true")
    ap.add_argument("--long-minutes", type=float, default=None)
    ap.add_argument("--out", default="/tmp/bench_run")
    ap.add_argument("--no-validate", action="store_true")
    ap.add_argument("--simulate-only", action="store_true",
                    help="place and design without timing them, then time simulate only")
    ap.add_argument("--placement", default=None, help="time simulate on this placement.json")
    ap.add_argument("--design", default=None, help="... and this design.json")
    ap.add_argument("--code", default=None, help="time the code unpacked in this folder")
    args = ap.parse_args()
    if args.code:
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [str(Path(args.code).resolve())] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    jobs = [Path(j).resolve() for j in args.jobs] or [REPO / "samples" / "apt" / f"{n}.apt"
                                            for n in ("stairway", "pocket", "fiveaxis")]
    if args.corpus:
        jobs += corpus_jobs(out)
    if args.long_minutes:
        p = out / f"long{args.long_minutes:g}.apt"
        subprocess.run([sys.executable, str(REPO / "benchmarks" / "long_job.py"), "--minutes",
                        str(args.long_minutes), "-o", str(p)], check=True)
        jobs.append(p)
    for job in jobs:
        d = out / job.stem
        d.mkdir(exist_ok=True)
        row = {"job": job.name, "load_average_1min": os.getloadavg()[0],
               "code": args.code or "this checkout"}
        given = args.placement is not None
        if given:
            (d / "placement.json").write_bytes(Path(args.placement).read_bytes())
            (d / "design.json").write_bytes(Path(args.design).read_bytes())
        elif args.simulate_only:
            for cmd, log in ((["place", str(job), "-o", str(d / "placement.json")], "place"),
                             (["design", str(job), "--placement", str(d / "placement.json"),
                               "-o", str(d / "design.json"), "--allow-chatter"], "design")):
                r = subprocess.run([*ROBOMILL, "-q", *cmd], cwd=d, capture_output=True,
                                   env={**os.environ, "NUMBA_NUM_THREADS": "1"})
                row[f"{log}_exit"] = r.returncode
        else:
            run = [*ROBOMILL, "-q", "run", str(job), "-o", str(d), "--allow-chatter"]
            if args.no_validate:
                run.append("--no-validate")
            row["run"] = _timed(run, d / "run.time.log")
        if (d / "placement.json").exists() and (d / "design.json").exists():
            sim = d / "sim_bench.npz"
            row["simulate"] = _timed([*ROBOMILL, "-q", "simulate", str(job), "--placement",
                                      str(d / "placement.json"), "--design",
                                      str(d / "design.json"), "-o", str(sim)]
                                     + (["--force"] if given else []),
                                     d / "simulate.time.log")
            sj = sim.with_suffix(".json")
            if sj.exists():
                s = json.loads(sj.read_text())
                row["machining_time_s"] = s.get("machining_time_s")
                row["program_time_s"] = s.get("program_time_s")
                row["simulation_npz_MB"] = sim.stat().st_size / 2 ** 20
                for k in ("run", "simulate"):
                    if k in row and row[k]["exit"] == 0:
                        row[k]["machining_over_wall"] = s["machining_time_s"] / row[k]["wall_s"]
                        row[k]["machining_over_cpu"] = s["machining_time_s"] / row[k]["cpu_s"]
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
