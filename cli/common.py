"""Shared pieces of the commands: the console, JSON output, error handling, exit codes."""

from __future__ import annotations

import functools
import json
import sys
import traceback
from collections.abc import Callable
from typing import Any

import click
from rich.console import Console

from robomill.artefacts import dumps_json
from robomill.errors import EXIT_INTERNAL, EXIT_IO, RobomillError, UnsafeJobError

EXIT_CODES_HELP = ("Exit codes: 0 ok; 1 job not safe to run (findings listed); 2 bad input "
                   "or usage; 3 I/O error; 70 internal error.")


class StageDefect(RobomillError):
    """A stage made a value that is not finite (NaN or infinity): a defect of that stage,
    never bad input, whichever stage finds it (exit 70, like any internal error). The
    message names the stage that made it, the quantity, the sample and its APT line."""

    exit_code = EXIT_INTERNAL

    def __init__(self, stage: str, quantity: str, value: float, *, apt_file: str | None = None,
                 artefact: str | None = None, index: tuple[int, ...] = (),
                 line: int | None = None, found_by: str | None = None) -> None:
        self.stage, self.quantity, self.value, self.line = stage, quantity, value, line
        if apt_file and line is not None:
            where = f"{apt_file}:{line}: "
        elif artefact or apt_file:
            where = f"{artefact or apt_file}: "
        else:
            where = ""
        at = f" at index {tuple(index)}" if index else ""
        if line is not None and not (apt_file and not artefact):
            at += f" (APT line {line})"
        by = f"; found by {found_by}" if found_by and found_by != stage else ""
        super().__init__(f"{where}the {stage} stage made a non-finite {quantity} ({value})"
                         f"{at}{by}: a defect of {stage}, not bad input")


# arrays of an artefact that may hold NaN by definition (docs/artefacts.md)
NAN_ALLOWED = frozenset({"feed_mm_min"})


def check_finite_arrays(arrays: dict, *, stage: str, apt_file: str | None = None,
                        artefact: str | None = None, found_by: str | None = None,
                        nan_allowed: frozenset[str] = NAN_ALLOWED) -> None:
    """Raise :class:`StageDefect` at the first non-finite value of a stage's float arrays
    (in sorted name order): the quantity, its index and the APT line of its sample (per
    sample arrays through ``line``; time series through ``time_s`` and
    ``sample_time_s``)."""
    import numpy as np

    line = arrays.get("line")
    P = None if line is None else len(line)
    for k in sorted(arrays):
        if k in nan_allowed:
            continue
        a = np.asarray(arrays[k])
        if a.dtype.kind not in "fc" or np.all(np.isfinite(a)):
            continue
        idx = tuple(int(x) for x in np.argwhere(~np.isfinite(a))[0])
        ln = None
        if P is not None and a.ndim >= 1 and idx:
            i = None
            if a.shape[0] == P and k != "time_s":
                i = idx[0]
            elif "time_s" in arrays and "sample_time_s" in arrays and \
                    a.shape[0] == len(arrays["time_s"]):
                t = float(np.asarray(arrays["time_s"])[idx[0]])
                st = np.asarray(arrays["sample_time_s"], dtype=np.float64)
                if np.isfinite(t) and np.all(np.isfinite(st)) and len(st):
                    i = int(min(len(st) - 1, np.searchsorted(st, t)))
            if i is not None:
                ln = int(np.asarray(line)[i])
        raise StageDefect(stage, k, a[idx].item(), apt_file=apt_file, artefact=artefact,
                          index=idx, line=ln, found_by=found_by)


class Ctx:
    """Per-invocation state: the consoles and the global flags."""

    def __init__(self, debug: bool = False, quiet: bool = False) -> None:
        self.debug = debug
        self.quiet = quiet
        # rich turns colour and markup off by itself when the stream is not a terminal
        self.out = Console(highlight=False, soft_wrap=True)
        self.err = Console(stderr=True, highlight=False, soft_wrap=True)

    @property
    def interactive(self) -> bool:
        return self.err.is_terminal and not self.quiet


def get_ctx() -> Ctx:
    ctx = click.get_current_context()
    root = ctx.find_root()
    if not isinstance(root.obj, Ctx):
        root.obj = Ctx()
    return root.obj


def print_json(obj: Any) -> None:
    """Write canonical JSON to stdout (sorted keys, NaN as null)."""
    sys.stdout.write(dumps_json(obj).decode("utf-8"))
    sys.stdout.flush()


def handle_errors(fn: Callable) -> Callable:
    """Turn robomill's errors into one message on stderr and the right exit code; anything
    else is an internal error (exit 70). ``--debug`` shows the traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        c = get_ctx()
        try:
            return fn(*args, **kwargs)
        except RobomillError as e:
            if c.debug:
                traceback.print_exc()
            label = ("not safe to run" if isinstance(e, UnsafeJobError) else
                     "internal error" if isinstance(e, StageDefect) else "error")
            click.echo(f"robomill: {label}: {e}", err=True)
            sys.exit(e.exit_code)
        except (click.exceptions.Exit, click.ClickException, click.Abort, SystemExit):
            raise
        except BrokenPipeError:
            # the reader of our output went away (e.g. `robomill check --json | head`):
            # nothing to report to it; silence the flush at exit and end like an I/O error
            import os
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            sys.exit(EXIT_IO)
        except KeyboardInterrupt:
            click.echo("robomill: interrupted", err=True)
            sys.exit(130)
        except Exception as e:  # noqa: BLE001 - the last line of defence
            if c.debug:
                traceback.print_exc()
            click.echo(f"robomill: internal error: {type(e).__name__}: {e} "
                       "(run with --debug for the traceback)", err=True)
            sys.exit(EXIT_INTERNAL)

    return wrapper


json_option = click.option("--json", "as_json", is_flag=True,
                           help="Write the result as JSON to stdout (nothing else on stdout).")
force_option = click.option("--force", is_flag=True,
                            help="Accept stale artefacts or newer schemas (at your own risk).")


def dump_findings_json(findings: Any) -> str:
    return json.dumps([f.to_dict() for f in findings], sort_keys=True)


def job_inputs(apt_file: str, tp: Any = None, material: str | None = None) -> dict:
    """The files a job reads, for :func:`robomill.artefacts.check_outputs`: the APT file,
    the STL stocks its annotations name (relative to its folder) and a material file."""
    from pathlib import Path

    out: dict = {"JOB.apt": apt_file}
    stock = getattr(tp, "stock", None)
    for s in getattr(stock, "solids", ()) or ():
        p = getattr(s, "path", None)
        if isinstance(p, str):
            q = Path(p)
            if not q.is_absolute():
                q = Path(apt_file).parent / q
            out[f"the stock STL of line {s.line}"] = str(q)
    if material and Path(material).is_file():
        out["--material"] = material
    return out


MAX_TOOL_DIAMETER_MM = 1000.0
"""The largest cutter a stage accepts: face mills end near 500 mm and a robot's spindle
carries far less; a larger CUTTER diameter is a mistyped value (1e6 mm allocated 7 GiB of
flute segments)."""

BYTES_PER_REVOLUTION = 300
"""Memory that grows with the simulated force steps: the per-revolution statistics (issue
15; the time steps themselves are held one chunk at a time), 176 B of float64 sums and
extremes per revolution while the loop runs and their float32 copies (104 B) for the
artefact, with a margin (docs/simulate.md, "Memory")."""


def check_tools(tp: Any, apt_file: str) -> None:
    """Refuse (exit 2, file:line) a cutter larger than :data:`MAX_TOOL_DIAMETER_MM`."""
    from robomill.errors import InputError

    for t in getattr(tp, "tools", ()):
        d = t.diameter_mm
        if not (d <= MAX_TOOL_DIAMETER_MM):
            raise InputError(f"CUTTER diameter {d:g} mm is larger than any milling tool",
                             file=apt_file, line=t.line,
                             expected=f"at most {MAX_TOOL_DIAMETER_MM:g} mm")


def release_memory() -> None:
    """Collect garbage and hand the allocator's free pages back to the system
    (glibc's ``malloc_trim``; elsewhere only the collection): between the stages of
    ``run``, so that one stage's freed arrays do not stay in the next one's resident set."""
    import ctypes
    import ctypes.util
    import gc

    gc.collect()
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        trim = getattr(libc, "malloc_trim", None)
    except OSError:
        trim = None
    if trim is not None:
        trim(0)


def memory_available_bytes() -> int:
    """The memory this process can still use: MemAvailable of /proc/meminfo (Linux), else
    the physical memory; the smaller of that and RLIMIT_AS when one is set."""
    import os
    import resource

    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 34
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        avail = min(avail, soft)
    return int(avail)


def force_steps_estimate(tp: Any, steps_per_rev: int, spindle_rpm: float | None = None,
                         feed_mm_min: float | None = None) -> tuple[float, int | None]:
    """The number of force time steps a simulation of ``tp`` takes (every feed move with
    the spindle on: its length / feed x speed / 60 x ``steps_per_rev``; the design's
    speed and feed when given) and the index of the move that needs the most."""
    import numpy as np

    from robomill.toolpath import KIND_FEED

    pos = np.asarray(tp.position_mm, dtype=np.float64)
    if len(pos) < 2:
        return 0.0, None
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    kind = np.asarray(tp.kind)[1:]
    rpm = (np.asarray(tp.spindle_rpm, dtype=np.float64)[1:] if spindle_rpm is None
           else np.full(len(seg), float(spindle_rpm)))
    feed = (np.asarray(tp.feed_mm_min, dtype=np.float64)[1:] if feed_mm_min is None
            else np.full(len(seg), float(feed_mm_min)))
    on = (kind == KIND_FEED) & (rpm > 0) & np.isfinite(rpm)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(on, seg / np.abs(feed) * rpm * steps_per_rev, 0.0)
    n = np.where(np.isfinite(n), n, np.inf)
    if not n.size or not np.any(n > 0):
        return 0.0, None
    return float(n.sum()), int(np.argmax(n)) + 1


def check_force_steps(tp: Any, apt_file: str, steps_per_rev: int,
                      spindle_rpm: float | None = None, feed_mm_min: float | None = None,
                      available: int | None = None) -> float:
    """Refuse (exit 2) a simulation whose force steps cannot fit in memory, with the
    estimate: more than half of :func:`memory_available_bytes` at
    :data:`BYTES_PER_REVOLUTION` per ``steps_per_rev`` steps. Returns the estimated steps."""
    from robomill.errors import InputError

    n, i = force_steps_estimate(tp, steps_per_rev, spindle_rpm, feed_mm_min)
    avail = memory_available_bytes() if available is None else available
    need = n / steps_per_rev * BYTES_PER_REVOLUTION
    if need > avail / 2:
        line = None if i is None else int(tp.line[i])
        feed = (tp.feed_mm_min[i] if feed_mm_min is None else feed_mm_min) if i is not None \
            else float("nan")
        raise InputError(
            f"the simulation would take {n:.3g} force steps ({steps_per_rev} per revolution; "
            f"about {need / 2**30:,.3g} GiB), more than this machine can hold (half of "
            f"{avail / 2**30:,.1f} GiB available); the most at this move, fed at "
            f"{feed:g} mm/min", file=apt_file, line=line,
            expected="a feed in mm/min that is not near zero, or fewer --steps-per-rev")
    return n
