"""Peak resident memory of every stage of `robomill run` in its own process (issue 15:
"Peak RSS of `run` <= 600 MB for any job, whatever its length").

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/stage_memory.py JOB.apt --out DIR
        [--code DIR] [-- extra run options]

Runs `robomill -q run JOB -o DIR/run --allow-chatter` in a child process that resets the
kernel's high-water mark of its resident set (VmHWM, by writing 5 to /proc/self/clear_refs,
Linux >= 4.0) before each stage and reads it after: each stage's own peak inside the one
process, with whatever the stages before it left resident (place, design, simulate,
compensate, the validation, emit-krl, the report). Prints one JSON line per stage (MB:
resident before, peak during, resident after; CPU seconds) and one for the whole process
(its peak as getrusage's ru_maxrss of the child). ``--code DIR``: the code unpacked in DIR
instead of this checkout (`git archive COMMIT | tar -x -C DIR; ln -s cli DIR/robomill_cli`),
for the "before" figures.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _status_mb(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) // 1024
    return -1


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def _inner(args: list[str]) -> None:
    """The child: `robomill run` with every stage's peak measured."""
    import click

    records = []

    def measured(name, fn):
        def call(*a, **kw):
            before = _status_mb("VmRSS")
            _reset_peak()
            cpu0 = time.process_time()
            try:
                return fn(*a, **kw)
            finally:
                records.append({"stage": name, "rss_before_mb": before,
                                "peak_mb": _status_mb("VmHWM"),
                                "rss_after_mb": _status_mb("VmRSS"),
                                "cpu_s": round(time.process_time() - cpu0, 2)})
        return call

    invoke = click.Context.invoke

    def stage_invoke(self, cb, *a, **kw):
        name = getattr(cb, "name", None)
        if name in ("place", "design", "simulate", "compensate", "emit-krl"):
            return measured(name, lambda: invoke(self, cb, *a, **kw))()
        return invoke(self, cb, *a, **kw)

    click.Context.invoke = stage_invoke
    import robomill.report
    import robomill_cli.run as run_mod
    run_mod._validate = measured("validation", run_mod._validate)
    robomill.report.build_report = measured("report", robomill.report.build_report)
    from robomill_cli.main import main
    code = 0
    try:
        main(args, standalone_mode=False)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    except Exception as e:  # noqa: BLE001 - reported, the benchmark goes on
        code = getattr(e, "exit_code", 70)
    for r in records:
        print("STAGE " + json.dumps(r), flush=True)
    sys.exit(code)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--inner":
        _inner(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("job")
    ap.add_argument("--out", required=True)
    ap.add_argument("--code", default=None)
    ap.add_argument("extra", nargs="*")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    if a.code:
        env["PYTHONPATH"] = str(Path(a.code).resolve()) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--inner", "-q", "run",
           str(Path(a.job).resolve()), "-o", str((out / "run").resolve()), "--allow-chatter",
           *a.extra]
    t0 = time.perf_counter()
    with open(out / "stage_memory.log", "w") as log:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=log, text=True, env=env,
                           cwd=out)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()
    for line in p.stdout.splitlines():
        if line.startswith("STAGE "):
            print(json.dumps({"job": Path(a.job).name, **json.loads(line[6:])}))
    print(json.dumps({"job": Path(a.job).name, "stage": "run (whole process)",
                      "exit": p.returncode, "peak_mb": ru.ru_maxrss // 1024,
                      "cpu_s": round(ru.ru_utime + ru.ru_stime, 1), "wall_s": round(wall, 1),
                      "load": [round(x, 1) for x in load]}))


if __name__ == "__main__":
    main()
