"""Reading back the KRL programs that robomill writes (the subset of KRL it emits: LIN
targets with ``$VEL.CP``, or spline blocks of SPL targets), so that tests and ``emit-krl``
can check the re-read poses against the intended ones."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robomill.errors import InputError

_NUM = r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"
_FRAME_RE = re.compile(
    rf"X\s+({_NUM}),\s*Y\s+({_NUM}),\s*Z\s+({_NUM}),\s*A\s+({_NUM}),\s*B\s+({_NUM}),"
    rf"\s*C\s+({_NUM})")
_LIN_RE = re.compile(r"^\s*LIN\s*\{(.*)\}\s*(C_DIS)?\s*$", re.I)
_VEL_RE = re.compile(rf"^\s*\$VEL\.CP\s*=\s*({_NUM})\s*$", re.I)
_CALL_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*\(\s*\)\s*$")
# a whole LIN line as robomill writes it (anything else goes the general way)
_LIN_FAST_RE = re.compile(
    rf"^\s*LIN \{{X ({_NUM}), Y ({_NUM}), Z ({_NUM}), A ({_NUM}), B ({_NUM}), C ({_NUM})\}}"
    rf"(?: C_DIS)?\s*$")
_ST_RE = re.compile(r"\bS\s+(\d+)\s*,\s*T\s+(\d+)")
# spline blocks as robomill writes them: SPLINE WITH $VEL.CP = v, SPL {…} [WITH $VEL.CP = v],
# ENDSPLINE [C_SPL]
_SPL_FAST_RE = re.compile(
    rf"^\s*SPL \{{X ({_NUM}), Y ({_NUM}), Z ({_NUM}), A ({_NUM}), B ({_NUM}), C ({_NUM})\}}"
    rf"(?: WITH \$VEL\.CP = ({_NUM}))?\s*$")
_SPLINE_RE = re.compile(rf"^\s*SPLINE(?:\s+WITH\s+\$VEL\.CP\s*=\s*({_NUM}))?\s*$", re.I)
_ENDSPLINE_RE = re.compile(r"^\s*ENDSPLINE(?:\s+C_SPL)?\s*$", re.I)


@dataclass(frozen=True)
class KrlRead:
    """A program read back: the LIN targets and speeds in order over all parts."""

    name: str
    base_frame: tuple[float, ...] | None
    tool_frame: tuple[float, ...] | None
    start_pose: tuple[float, ...]
    status: int
    turn: int
    poses: np.ndarray
    vel_m_s: np.ndarray
    parts: tuple[str, ...]
    spline_blocks: int = 0


def _frame(text: str, where: str) -> tuple[float, ...]:
    m = _FRAME_RE.search(text)
    if not m:
        raise InputError("expected a frame {X …, Y …, Z …, A …, B …, C …}", file=where,
                         text=text.strip())
    return tuple(float(g) for g in m.groups())


def read_krl(files: Mapping[str, str], name: str) -> KrlRead:
    """Read back a program from its files' text (``{filename: text}``)."""
    src_name = f"{name}.src"
    if src_name not in files:
        raise InputError("no such KRL program file", file=src_name)
    dat = files.get(f"{name}.dat", "")
    m = re.search(r"DECL\s+E6POS\s+XSTART\s*=\s*\{(.*)\}", dat)
    if not m:
        raise InputError("no XSTART declaration", file=f"{name}.dat")
    start = _frame(m.group(1), f"{name}.dat")
    st = _ST_RE.search(m.group(1))
    if not st:
        raise InputError("XSTART has no status and turn", file=f"{name}.dat")
    base = tool = None
    poses: list[tuple[float, ...]] = []
    vels: list[float] = []
    parts: list[str] = []
    vel = math.nan

    block_vel: float | None = None   # inside a spline block: its speed
    blocks = 0

    def scan(fname: str, top: bool) -> None:
        nonlocal base, tool, vel, block_vel, blocks
        for lineno, line in enumerate(files[fname].split("\n"), start=1):
            if (mf := _LIN_FAST_RE.match(line)) is not None:  # the common case, one match
                poses.append(tuple(map(float, mf.groups())))
                vels.append(vel)
                continue
            if (ms := _SPL_FAST_RE.match(line)) is not None:
                if block_vel is None:
                    raise InputError("SPL outside a SPLINE block", file=fname, line=lineno)
                g = ms.groups()
                poses.append(tuple(map(float, g[:6])))
                vels.append(float(g[6]) if g[6] is not None else block_vel)
                continue
            s = line.strip()
            if not s or s.startswith(";") or s.startswith("&"):
                continue
            if (mb := _SPLINE_RE.match(s)) is not None:
                if block_vel is not None:
                    raise InputError("SPLINE inside a SPLINE block", file=fname, line=lineno)
                block_vel = float(mb.group(1)) if mb.group(1) is not None else vel
                blocks += 1
                continue
            if _ENDSPLINE_RE.match(s):
                if block_vel is None:
                    raise InputError("ENDSPLINE without SPLINE", file=fname, line=lineno)
                block_vel = None
                continue
            if block_vel is not None:
                raise InputError("a statement inside a SPLINE block", file=fname, line=lineno,
                                 text=s)
            if top and s.upper().startswith("$BASE") and "FRAME" in s.upper():
                base = _frame(s, f"{fname}:{lineno}")
            elif top and s.upper().startswith("$TOOL") and "FRAME" in s.upper():
                tool = _frame(s, f"{fname}:{lineno}")
            elif mv := _VEL_RE.match(s):
                vel = float(mv.group(1))
            elif ml := _LIN_RE.match(s):
                poses.append(_frame(ml.group(1), f"{fname}:{lineno}"))
                vels.append(vel)
            elif top and (mc := _CALL_RE.match(s)):
                part = mc.group(1)
                if f"{part}.src" not in files:
                    raise InputError(f"calls part {part} whose file is missing",
                                     file=fname, line=lineno)
                parts.append(part)
                scan(f"{part}.src", False)

    try:
        scan(src_name, True)
    finally:
        # scan is a recursive closure, a reference cycle through its own cell: emptied,
        # or the parsed lists (~230 B a pose: 42 MB for a one-hour program) stay alive
        # until the cyclic collector's oldest generation runs
        scan = None  # noqa: F841
    if block_vel is not None:
        raise InputError("a SPLINE block is not closed with ENDSPLINE", file=src_name)
    return KrlRead(name, base, tool, start, int(st.group(1)), int(st.group(2)),
                   np.array(poses, dtype=np.float64).reshape(-1, 6), np.array(vels),
                   tuple(parts), blocks)


def read_krl_folder(src_path: str | Path) -> KrlRead:
    """Read back ``NAME.src`` and the files next to it."""
    p = Path(src_path)
    if not p.is_file():
        raise InputError("no such file", file=str(p))
    files = {q.name: q.read_text(encoding="ascii") for q in p.parent.iterdir()
             if q.suffix.lower() in (".src", ".dat")}
    return read_krl(files, p.stem)
