"""A virtual KUKA controller for the motion subset of KRL (``robomill krl-check``): it reads a
program the way a KRC4 (KSS 8.3 and later) runs it, statement by statement, and checks the
commanded motion on robomill's robot model.

Two steps, both pure (no printing, no files written):

1. :func:`read_krl_program` reads ``NAME.src`` with its ``NAME.dat`` and every sub-program
   it calls (local ``DEF`` blocks of the same file, or sibling ``.src`` files such as
   robomill's parts ``NAME_P01( )``) and interprets the statements in order: ``$BASE``,
   ``$TOOL`` (inline frames, ``$NULLFRAME``, ``BASE_DATA[n]``/``TOOL_DATA[n]``), ``$LOAD``,
   ``$VEL.CP``, ``$APO.*``, ``$ORI_TYPE``, ``$ADVANCE``, ``$IPO_MODE``, ``BAS (...)``,
   ``PTP``/``SPTP``/``LIN``/``SLIN`` and ``SPLINE ... ENDSPLINE [C_SPL]`` blocks of ``SPL``/
   ``SLIN`` segments (``WITH $VEL.CP = v`` on the block or on a segment), approximation
   (``C_DIS``, ``C_PTP``, ``C_VEL``, ``C_ORI``, ``C_SPL``), E6POS/POS/E3POS/FRAME and
   E6AXIS/AXIS targets inline or declared in the ``.dat``, ``WAIT SEC``, ``$OUT[n]``,
   ``$ANOUT[n]`` and ``HALT``. Every other statement is listed with file and line: KRL
   that does not change the commanded path (interrupts, ``$ACC.CP``, ``PDAT_ACT`` ...) as
   *not modelled*, variables and control flow (``DECL`` in a ``.src``, ``IF``, loops,
   ``GOTO``, user variables) as *control flow*, and anything else as *unknown*. A
   malformed statement (an unterminated ``{``, a target that is not a pose, ``SPL`` outside
   a spline block, a name that is not declared ...) raises :class:`InputError` naming file,
   line and text.

2. :func:`check_krl_program` runs the robot model's inverse kinematics along the motion
   with the controller's rules (KUKA: the programmed Status and Turn are used only by PTP
   motions; a CP motion keeps the Status it starts with and its Turn follows the path): the
   first PTP's S and T select the configuration, a PTP without S and T keeps the Status and
   takes the Turn of the shortest motion, CP motions are tracked continuously
   (``robomill.compensate.track_ik``) from the analytic solution nearest to the previous
   pose, and ``robomill.compensate.check_path`` checks reach, joint limits, singular poses,
   Status changes and joint speeds at the programmed ``$VEL.CP``. CP segments longer than
   ``max_step_mm`` (or turning more than ``max_step_deg``) are checked at inner samples on
   the straight line (``LIN``, ``SLIN``; the chord for ``SPL``) with the orientation
   interpolated as a rotation about one axis (``$ORI_TYPE = #VAR``), or kept
   (``#CONSTANT``). Block times are compared with the interpolation cycle: every ``LIN``
   (``SLIN`` outside a spline block) is one block, a ``SPLINE`` block is one block whose
   segments the controller interpolates.

Frames: a Cartesian target is the TCP (``$TOOL``) in ``$BASE``; ``$BASE`` is given in the
robot's base frame, which is robomill's world. The robot model computes its own TCP,
``RobotModel.kuka_flange_T_tool()`` in KUKA's FLANGE (frame 8), so each target becomes
``world_T_flange = $BASE @ base_T_tcp @ inv($TOOL)`` and the model's TCP
``world_T_flange @ kuka_flange_T_tool()``. Units inside: mm and rad; degrees only where KRL
has them (A, B, C and A1..A6 as read, and in messages).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robomill.artefacts import read_input_bytes
from robomill.errors import InputError

# ----------------------------------------------------------------------------------------
# constants
# ----------------------------------------------------------------------------------------

IPO_CYCLE_S = 0.012
"""The KRC4's interpolation cycle (12 ms; docs/krl-check.md)."""

# motion kinds (the NPZ's ``kind``)
PTP, LIN, SLIN, SPL, SPTP = 0, 1, 2, 3, 4
KIND_NAMES = ("PTP", "LIN", "SLIN", "SPL", "SPTP")
_KIND = {"PTP": PTP, "LIN": LIN, "SLIN": SLIN, "SPL": SPL, "SPTP": SPTP}
_JOINT_KINDS = (PTP, SPTP)

# approximation of a target (the NPZ's ``approximation``)
APPROX_NAMES = ("", "C_DIS", "C_PTP", "C_VEL", "C_ORI", "C_SPL")
_APPROX = {n: i for i, n in enumerate(APPROX_NAMES) if n}

_N = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# a whole motion line as robomill writes it: the common case, one match per target
_F = r"-?[0-9]+\.[0-9]+"
# a whole motion line as robomill writes it (fixed decimals, no WITH): the common case, one
# match per target; its six numbers are parsed in bulk at the end
_FAST_RE = re.compile(
    rf"[ \t]*(LIN|SLIN|SPL) \{{X {_F}, Y {_F}, Z {_F}, A {_F}, B {_F}, C {_F}\}}"
    rf"( C_DIS| C_SPL| C_VEL| C_ORI)?[ \t]*$")
# the characters of such a line that are not part of its numbers
_NOT_NUMBER = str.maketrans({ch: " " for ch in "LINSPXYZABCE{},_DVOR\t"})
_NUM_RE = re.compile(rf"^{_N}$")
_NAME = r"[A-Za-z_$][A-Za-z0-9_$]*"
_MOTION_RE = re.compile(r"^(PTP|SPTP|LIN|SLIN|SPL)\b\s*(.*)$", re.I)
_UNSUPPORTED_MOTION_RE = re.compile(
    r"^(CIRC|SCIRC|PTP_REL|LIN_REL|CIRC_REL|SPTP_REL|SLIN_REL|SCIRC_REL|SPL_REL|"
    r"PTP_SPLINE|ASYPTP|ASYCANCEL|ASYSTOP|ASYCONT)\b", re.I)
_CALL_RE = re.compile(rf"^({_NAME})\s*\((.*)\)$")
_ASSIGN_RE = re.compile(r"^([A-Za-z_$][A-Za-z0-9_$.]*(?:\[[^\]]*\])?(?:\.[A-Za-z0-9_$]+)*)"
                        r"\s*=(?!=)\s*(.*)$")
_DEF_RE = re.compile(rf"^(?:GLOBAL\s+)?DEF\s+({_NAME})\s*\((.*)\)$", re.I)
_DEFFCT_RE = re.compile(r"^(?:GLOBAL\s+)?DEFFCT\b", re.I)
_DECL_RE = re.compile(
    rf"^(?:DECL\s+)?(?:GLOBAL\s+)?(?:CONST\s+)?({_NAME})\s+({_NAME})\s*=\s*(.*)$", re.I)
_WAIT_SEC_RE = re.compile(rf"^WAIT\s+SEC\s+({_N})$", re.I)
_INDEX_RE = re.compile(r"^(\$?[A-Z_]+)\[\s*(\d+)\s*\]$")
_BAS_RE = re.compile(r"^BAS\s*\(\s*#([A-Z_]+)\s*(?:,\s*([^)]*?))?\s*\)$", re.I)

_CONTROL_FLOW = {"IF", "ELSE", "ENDIF", "FOR", "ENDFOR", "WHILE", "ENDWHILE", "LOOP",
                 "ENDLOOP", "REPEAT", "UNTIL", "SWITCH", "CASE", "DEFAULT", "ENDSWITCH",
                 "GOTO", "EXIT", "RETURN", "DECL", "SIGNAL", "STRUC", "ENUM"}
_NOT_MODELLED_WORDS = {"INTERRUPT", "GLOBAL", "TRIGGER", "CONTINUE", "BRAKE", "WAIT",
                       "ANIN", "ANOUT", "PULSE", "EXT", "EXTFCT", "CWRITE", "CREAD",
                       "INI", "IMPORT", "RESUME", "ON_ERROR_PROCEED", "ERR_RAISE"}
_NOT_MODELLED_VARS = ("$ACC", "$ACC_AXIS", "$VEL_AXIS", "$VEL.ORI", "$APO.CPTP",
                      "$APO.CVEL", "$APO.CORI", "$BWDSTART", "$H_POS", "$CIRC_TYPE",
                      "$TIMER", "$TIMER_STOP", "$TIMER_FLAG", "$FLAG", "$CYCFLAG",
                      "$ACT_BASE", "$ACT_TOOL", "$ACT_EX_AX", "$SPL_", "$ORI_",
                      "$GEAR_JERK", "$JERK", "$TOOL_DIRECTION", "$LOOP_", "$STOPMESS",
                      "$APO.CPTP", "$CP_VEL_TYPE", "$VEL_EXTAX", "$ACC_EXTAX", "$SEN_",
                      "$TORQ", "$ECO_LEVEL", "$OV_PRO", "$DIST_NEXT", "$CYCLE")
_NOT_MODELLED_NAMES = ("PDAT_ACT", "LDAT_ACT", "PPDAT", "LCPDAT")

_CART_KEYS = ("X", "Y", "Z", "A", "B", "C")
_AXIS_KEYS = ("A1", "A2", "A3", "A4", "A5", "A6")
_EXT_KEYS = ("E1", "E2", "E3", "E4", "E5", "E6")
_POSE_TYPES = {"E6POS", "POS", "E3POS", "FRAME", "E6AXIS", "AXIS", "E3AXIS"}


# ----------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class KrlNote:
    """A statement that the controller model lists: ``category`` is ``unknown``,
    ``not_modelled`` or ``control_flow``."""

    category: str
    file: str
    line: int
    text: str

    def to_dict(self) -> dict:
        return {"category": self.category, "file": self.file, "line": self.line,
                "text": self.text}


@dataclass(frozen=True)
class KrlFinding:
    """One finding of the check, at a file and line of the program."""

    kind: str
    message: str
    file: str | None = None
    line: int | None = None
    severity: str = "error"  # "error": the program is not safe to run

    def to_dict(self) -> dict:
        return {"kind": self.kind, "message": self.message, "file": self.file,
                "line": self.line, "severity": self.severity}

    @property
    def where(self) -> str:
        if self.file is None:
            return ""
        return f"{self.file}:{self.line}" if self.line is not None else self.file


@dataclass(frozen=True)
class FrameState:
    """``$BASE`` and ``$TOOL`` in force for some targets: 4x4 (mm) or None when unknown,
    with how each was set (the statement, or ``BASE_DATA[n]`` ...)."""

    base: np.ndarray | None
    tool: np.ndarray | None
    base_text: str
    tool_text: str
    base_where: str
    tool_where: str


@dataclass(frozen=True)
class KrlProgram:
    """A program as the controller model read it: its motion targets in order (over every
    sub-program), their modal state, and what else it found.

    Per target ``i``: ``kind`` (PTP, LIN, SLIN, SPL, SPTP), ``xyzabc`` (mm, deg, in the
    target's ``$BASE``; NaN for an axis target or a component the program left to the
    current position), ``axes_deg`` (A1..A6 of an axis target, NaN otherwise), ``status``
    and ``turn`` (-1 where not programmed), ``vel_m_s`` (the programmed ``$VEL.CP`` of the
    motion ending there; NaN if none was set), ``approximation`` (index into
    :data:`APPROX_NAMES`), ``block`` (one id per LIN/PTP, one per SPLINE block),
    ``frame`` (index into ``frames``), ``ori_type`` (0 #VAR, 1 #CONSTANT, 2 #JOINT),
    ``file`` (index into ``files``), ``line`` and ``apo_cdis_mm`` (``$APO.CDIS`` in force,
    NaN if never set).
    """

    name: str
    files: tuple[str, ...]
    kind: np.ndarray
    xyzabc: np.ndarray
    axes_deg: np.ndarray
    status: np.ndarray
    turn: np.ndarray
    vel_m_s: np.ndarray
    approximation: np.ndarray
    block: np.ndarray
    frame: np.ndarray
    ori_type: np.ndarray
    file: np.ndarray
    line: np.ndarray
    apo_cdis_mm: np.ndarray
    frames: tuple[FrameState, ...]
    notes: tuple[KrlNote, ...]
    findings: tuple[KrlFinding, ...]
    settings: dict = field(default_factory=dict)
    io: tuple[dict, ...] = ()
    load: dict | None = None
    calls: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.kind)

    def where(self, i: int) -> str:
        return f"{self.files[int(self.file[i])]}:{int(self.line[i])}"


# ----------------------------------------------------------------------------------------
# aggregates: {X 1, Y 2, ...}, {FRAME: ...}, {M 5, CM {X ...}, J {X ...}}
# ----------------------------------------------------------------------------------------

_TOKEN_RE = re.compile(rf"\s*(?:({_N})|('[^']*')|(#[A-Za-z_][A-Za-z0-9_]*)|"
                       rf"([A-Za-z_$][A-Za-z0-9_$\[\]]*)|(\"[^\"]*\")|([{{}},:]))")


def parse_aggregate(text: str, file: str, line: int) -> tuple[str | None, dict, str]:
    """The aggregate at the start of ``text``: (its type prefix or None, {name: value},
    the rest of the text). Values are floats, strings ('B010', #ENUM, "text") or nested
    dicts. Raises InputError (file, line, text) if it is not a well-formed aggregate."""
    pos = 0

    def fail(msg: str) -> InputError:
        return InputError(msg, file=file, line=line, text=text.strip())

    def token() -> tuple[int, str]:
        nonlocal pos
        m = _TOKEN_RE.match(text, pos)
        if not m or m.end() == pos:
            if text[pos:].strip() == "":
                raise fail("unterminated aggregate: '{' without '}'")
            raise fail(f"unexpected text {text[pos:].strip()[:20]!r} in an aggregate")
        pos = m.end()
        for k in range(1, 7):
            if m.group(k) is not None:
                return k, m.group(k)
        raise fail("unreadable aggregate")  # pragma: no cover - one group always matches

    def agg() -> tuple[str | None, dict]:
        kind, tok = token()
        if tok != "{":
            raise fail("expected '{'")
        out: dict = {}
        prefix = None
        # an optional type prefix: {FRAME: ...}
        save = pos
        k1, t1 = token()
        if k1 == 4:
            k2, t2 = token()
            if t2 == ":":
                prefix = t1.upper()
            else:
                _set_pos(save)
        elif t1 == "}":
            return prefix, out
        else:
            _set_pos(save)
        while True:
            kname, name = token()
            if name == "}" and not out:
                return prefix, out
            if kname != 4:
                raise fail(f"expected a component name, found {name!r}")
            save2 = pos
            kv, v = token()
            if v == "{":
                _set_pos(save2)
                _, value = agg()
            elif kv == 1:
                value = float(v)
            elif kv in (2, 3, 5):
                value = v
            elif kv == 4 and v.upper() in ("TRUE", "FALSE"):
                value = v.upper() == "TRUE"
            else:
                raise fail(f"component {name} has no constant value")
            key = name.upper()
            if key in out:
                raise fail(f"component {name} given twice")
            out[key] = value
            ks, sep = token()
            if sep == "}":
                return prefix, out
            if sep != ",":
                raise fail(f"malformed value of component {name} (expected ',' or '}}' "
                           "after its value)")

    def _set_pos(p: int) -> None:
        nonlocal pos
        pos = p

    if text.count("{") != text.count("}"):
        raise fail("unbalanced braces: '{' without '}'" if text.count("{") > text.count("}")
                   else "unbalanced braces: '}' without '{'")
    prefix, out = agg()
    return prefix, out, text[pos:]


def _number(v, what: str, file: str, line: int, text: str) -> float:
    if isinstance(v, float):
        return v
    raise InputError(f"{what} is not a number", file=file, line=line, text=text)


def _status_value(v, file: str, line: int, text: str) -> int:
    """S or T: a number or a bit string 'B0110' (or 'H1F')."""
    if isinstance(v, float):
        if v != int(v) or v < 0:
            raise InputError("S and T must be integers >= 0", file=file, line=line, text=text)
        return int(v)
    if isinstance(v, str) and len(v) > 3 and v[0] == "'" and v[-1] == "'":
        body = v[1:-1]
        try:
            if body[0] in "Bb":
                return int(body[1:], 2)
            if body[0] in "Hh":
                return int(body[1:], 16)
        except ValueError:
            pass
    raise InputError("S and T must be integers or bit strings like 'B010'", file=file,
                     line=line, text=text)


@dataclass(frozen=True)
class _Pose:
    """A pose value read from KRL: Cartesian (6 values, NaN where not given) or axes."""

    cart: tuple[float, ...] | None
    axes: tuple[float, ...] | None
    status: int = -1
    turn: int = -1
    ext_nonzero: bool = False


def pose_from_aggregate(prefix: str | None, comps: dict, file: str, line: int,
                        text: str) -> _Pose:
    """A FRAME/POS/E6POS (X..C, S, T, E1..E6) or AXIS/E6AXIS (A1..A6, E1..E6) value.
    Missing components are NaN (KRL takes them from the current position)."""
    keys = set(comps)
    cart = keys & set(_CART_KEYS)
    axes = keys & set(_AXIS_KEYS)
    allowed = set(_CART_KEYS) | {"S", "T"} | set(_EXT_KEYS) | set(_AXIS_KEYS)
    bad = sorted(keys - allowed)
    if bad:
        raise InputError(f"unknown component {bad[0]} in a pose", file=file, line=line,
                         text=text, expected="X, Y, Z, A, B, C, S, T, E1..E6 or A1..A6")
    if cart and axes:
        raise InputError("a pose mixes Cartesian (X..C) and axis (A1..A6) components",
                         file=file, line=line, text=text)
    if prefix is not None and prefix not in _POSE_TYPES:
        raise InputError(f"{prefix} is not a pose type", file=file, line=line, text=text,
                         expected="FRAME, POS, E6POS, AXIS or E6AXIS")
    ext = any(k in comps and _number(comps[k], k, file, line, text) != 0.0 for k in _EXT_KEYS)
    is_axes = bool(axes) or (prefix in ("AXIS", "E6AXIS", "E3AXIS"))
    if is_axes:
        if prefix in ("FRAME", "POS", "E6POS", "E3POS") or "S" in keys or "T" in keys:
            raise InputError("an axis pose has no S, T or X..C", file=file, line=line,
                             text=text)
        vals = tuple(_number(comps[k], k, file, line, text) if k in comps else math.nan
                     for k in _AXIS_KEYS)
        return _Pose(None, vals, ext_nonzero=ext)
    if not cart and "S" not in keys and "T" not in keys and not ext:
        raise InputError("a pose without components", file=file, line=line, text=text)
    vals = tuple(_number(comps[k], k, file, line, text) if k in comps else math.nan
                 for k in _CART_KEYS)
    s = _status_value(comps["S"], file, line, text) if "S" in comps else -1
    t = _status_value(comps["T"], file, line, text) if "T" in comps else -1
    if prefix == "FRAME" and (s >= 0 or t >= 0):
        raise InputError("a FRAME has no S or T", file=file, line=line, text=text)
    return _Pose(vals, None, s, t, ext)


def _frame_matrix(x: tuple[float, ...]) -> np.ndarray:
    """4x4 of a KUKA frame X, Y, Z (mm), A, B, C (deg, Z-Y'-X'')."""
    from robomill.rotations import matrix_from_abc_deg
    T = np.eye(4)
    T[:3, :3] = matrix_from_abc_deg(x[3], x[4], x[5])
    T[:3, 3] = x[:3]
    return T


# ----------------------------------------------------------------------------------------
# files
# ----------------------------------------------------------------------------------------

def _strip_comment(line: str) -> str:
    if ";" not in line:
        return line.strip()
    if '"' not in line:
        return line.split(";", 1)[0].strip()
    out, quoted = [], False
    for ch in line:
        if ch == '"':
            quoted = not quoted
        elif ch == ";" and not quoted:
            break
        out.append(ch)
    return "".join(out).strip()


@dataclass
class _Module:
    """A .src file: its DEF blocks (name -> (first body line index, END line index)), and
    its lines; the .dat's declarations."""

    name: str
    src_name: str
    lines: list[str]
    defs: dict
    main: str
    dat_name: str | None
    decls: dict
    dat_globals: dict


def _read_text(path: Path) -> str:
    return read_input_bytes(path).decode("latin-1")  # latin-1: any byte is a character


def _split_lines(text: str) -> list[str]:
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


_DEF_LINE_RE = re.compile(r"[ \t]*(?:GLOBAL[ \t]+)?(?:DEF|DEFFCT|END|ENDFCT)\b", re.I)


def _candidate_lines(lines: list[str], pattern: re.Pattern) -> list[tuple[int, str]]:
    """(index, line) of the lines that match ``pattern`` (DEF/END lines are rare: the text
    is searched for the words, and only the lines holding one are matched)."""
    text = "\n".join(lines).upper()
    starts = []
    for word in ("DEF", "END"):
        k = text.find(word)
        while k >= 0:
            starts.append(k)
            k = text.find(word, k + 3)
    out = []
    seen = -1
    nl_pos = 0
    line_no = 0
    for pos in sorted(starts):
        line_no += text.count("\n", nl_pos, pos)
        nl_pos = pos
        if line_no != seen and pattern.match(lines[line_no]):
            out.append((line_no, lines[line_no]))
        seen = line_no
    return out


def _scan_defs(src_name: str, lines: list[str]) -> tuple[dict, str]:
    """The DEF ... END blocks of a .src file: {NAME: (def line index, end line index)}, and
    the first one's name (the module's program)."""
    defs: dict = {}
    first = None
    open_name, open_at = None, -1
    for i, raw in _candidate_lines(lines, _DEF_LINE_RE):
        s = _strip_comment(raw)
        u = s.upper()
        if u.startswith("DEF ") or u.startswith("GLOBAL DEF ") or u.startswith("DEF\t"):
            m = _DEF_RE.match(s)
            if not m:
                raise InputError("malformed DEF line", file=src_name, line=i + 1, text=s,
                                 expected="DEF NAME( )")
            if open_name is not None:
                raise InputError(f"DEF {m.group(1)} inside DEF {open_name} (no END)",
                                 file=src_name, line=i + 1, text=s)
            open_name, open_at = m.group(1).upper(), i
            first = first or open_name
        elif _DEFFCT_RE.match(s):
            if open_name is not None:
                raise InputError("DEFFCT inside a DEF (no END)", file=src_name, line=i + 1,
                                 text=s)
            open_name, open_at = "#FCT", i
        elif u == "END" or u == "ENDFCT":
            if open_name is None:
                raise InputError(f"{u} without DEF", file=src_name, line=i + 1, text=s)
            if open_name != "#FCT":
                defs[open_name] = (open_at, i)
            open_name = None
    if open_name is not None:
        raise InputError(f"DEF {open_name} has no END", file=src_name, line=open_at + 1)
    if first is None:
        raise InputError("no DEF in the program file", file=src_name)
    return defs, first


def _read_dat(dat_name: str, text: str, notes: list[KrlNote]) -> tuple[dict, dict]:
    """The pose declarations of a .dat: ({NAME: (_Pose, line)}, {GLOBAL NAME: ...}); FDAT
    declarations (an inline form's tool and base numbers) as {NAME: (dict, line)}.
    Declarations of other types (PDAT, LDAT, INT, ...) are data the motion does not use."""
    decls: dict = {}
    globs: dict = {}
    started = ended = False
    for i, raw in enumerate(_split_lines(text), start=1):
        s = _strip_comment(raw)
        if not s or s.startswith("&"):
            continue
        u = s.upper()
        if u.startswith("DEFDAT"):
            if started:
                raise InputError("second DEFDAT", file=dat_name, line=i, text=s)
            started = True
            continue
        if u == "ENDDAT":
            if not started:
                raise InputError("ENDDAT without DEFDAT", file=dat_name, line=i, text=s)
            ended = True
            continue
        if not started or ended:
            raise InputError("statement outside DEFDAT ... ENDDAT", file=dat_name, line=i,
                             text=s)
        if u.startswith("EXTERNAL DECLARATIONS") or u.startswith("EXT "):
            continue
        if "{" in s or "}" in s:
            if s.count("{") != s.count("}"):
                raise InputError("unbalanced braces: '{' without '}'", file=dat_name,
                                 line=i, text=s)
        m = _DECL_RE.match(s)
        if not m:
            if u.startswith("DECL ") or u.startswith("INT ") or u.startswith("REAL ") \
                    or u.startswith("BOOL ") or u.startswith("CHAR "):
                continue  # a declaration without a value
            notes.append(KrlNote("unknown", dat_name, i, s))
            continue
        typ, name, value = m.group(1).upper(), m.group(2).upper(), m.group(3)
        if typ == "FDAT" and value.strip().startswith("{"):
            _, comps, _ = parse_aggregate(value, dat_name, i)
            decls[name] = (comps, i)      # the frame numbers of an inline form
            continue
        if typ not in _POSE_TYPES:
            continue
        prefix, comps, rest = parse_aggregate(value, dat_name, i)
        if rest.strip():
            raise InputError("text after the value", file=dat_name, line=i, text=s)
        pose = pose_from_aggregate(prefix or typ, comps, dat_name, i, s)
        if (typ in ("AXIS", "E6AXIS", "E3AXIS")) != (pose.axes is not None):
            raise InputError(f"{name} is declared {typ} but its value is not", file=dat_name,
                             line=i, text=s)
        decls[name] = (pose, i)
        if " GLOBAL " in f" {u} ":
            globs[name] = (pose, i)
    if started and not ended:
        raise InputError("DEFDAT without ENDDAT", file=dat_name)
    return decls, globs


# ----------------------------------------------------------------------------------------
# the reader / interpreter
# ----------------------------------------------------------------------------------------

class _Reader:
    """Interprets the statements in the order the controller runs them."""

    def __init__(self, folder: Path, base_data: Mapping[int, tuple] | None,
                 tool_data: Mapping[int, tuple] | None, max_call_depth: int = 20) -> None:
        self.folder = folder
        self.entries = {p.name.upper(): p for p in folder.iterdir()} if folder.is_dir() else {}
        self.modules: dict[str, _Module] = {}
        self.files: list[str] = []
        self.file_ids: dict[str, int] = {}
        self.notes: list[KrlNote] = []
        self.findings: list[KrlFinding] = []
        self.base_data = {None if k is None else int(k): _frame_matrix(tuple(v))
                          for k, v in (base_data or {}).items()}
        self.tool_data = {None if k is None else int(k): _frame_matrix(tuple(v))
                          for k, v in (tool_data or {}).items()}
        self.max_call_depth = max_call_depth
        # targets
        self.poses: list[tuple] = []
        self.states: list[tuple] = []  # (kind, vel, approx, spline, frame, ori, file, cdis)
        self.state_of: dict[tuple, int] = {}
        self.sidx: list[int] = []           # per target: its state
        self.fast_lines: list[str] = []     # the lines of the targets whose pose is None
        self.tline: list[int] = []          # per target: its line
        self.version = 0                    # bumped by every change of the modal state
        self.axes: dict[int, tuple] = {}
        self.st: dict[int, tuple] = {}
        # modal state
        self.base: np.ndarray | None = np.eye(4)
        self.tool: np.ndarray | None = np.eye(4)
        self.base_text, self.tool_text = "$NULLFRAME (not set)", "$NULLFRAME (not set)"
        self.base_where = self.tool_where = ""
        self.base_set = self.tool_set = False
        self.frames: list[FrameState] = []
        self.frame_id = -1
        self.vel = math.nan
        self.settings: dict = {"$APO.CDIS": None, "$ORI_TYPE": None, "$ADVANCE": None,
                               "$IPO_MODE": None, "ptp_vel_percent": None}
        self.ori = 0
        self.io: list[dict] = []
        self.load: dict | None = None
        self.calls: list[str] = []
        self.n_splines = 0
        self._cur_decls: dict = {}
        self.spline: dict | None = None
        self.ext_warned = False
        self.fdat: tuple | None = (0, 0, "#BASE", "the default FDAT")  # tool, base numbers
        self._new_frame()

    # -- state ------------------------------------------------------------------------
    def _new_frame(self) -> None:
        self.frames.append(FrameState(self.base, self.tool, self.base_text, self.tool_text,
                                      self.base_where, self.tool_where))
        self.frame_id = len(self.frames) - 1
        self.version += 1

    def _file_id(self, name: str) -> int:
        fid = self.file_ids.get(name)
        if fid is None:
            fid = self.file_ids[name] = len(self.files)
            self.files.append(name)
        return fid

    def note(self, category: str, file: str, line: int, text: str) -> None:
        self.notes.append(KrlNote(category, file, line, text))

    # -- modules ----------------------------------------------------------------------
    def module(self, name: str, fname: str | None = None, line: int | None = None) -> _Module:
        key = name.upper()
        mod = self.modules.get(key)
        if mod is not None:
            return mod
        p = self.entries.get(f"{key}.SRC")
        if p is None:
            raise InputError(f"program file {name}.src not found in {self.folder}",
                             file=fname, line=line)
        lines = _split_lines(_read_text(p))
        defs, main = _scan_defs(p.name, lines)
        decls: dict = {}
        globs: dict = {}
        dat = self.entries.get(f"{key}.DAT")
        if dat is not None:
            decls, globs = _read_dat(dat.name, _read_text(dat), self.notes)
        mod = _Module(key, p.name, lines, defs, main, dat.name if dat else None, decls, globs)
        self.modules[key] = mod
        return mod

    def lookup(self, mod: _Module, name: str, fname: str, line: int, text: str):
        key = name.upper()
        if key in mod.decls and isinstance(mod.decls[key][0], _Pose):
            return mod.decls[key][0]
        for other in self.modules.values():
            if key in other.dat_globals:
                return other.dat_globals[key][0]
        where = mod.dat_name or f"{mod.name}.dat (absent)"
        raise InputError(f"{name} is not declared in {where}", file=fname, line=line,
                         text=text, expected="a pose declared in the program's .dat "
                         "(global data such as $config.dat is not read)")

    # -- running ----------------------------------------------------------------------
    def run_program(self, mod: _Module, proc: str, depth: int, stack: tuple) -> None:
        if depth > self.max_call_depth:
            raise InputError(f"sub-program calls nested deeper than {self.max_call_depth}",
                             file=mod.src_name)
        start, end = mod.defs[proc]
        fname = mod.src_name
        saved_decls = self._cur_decls
        self._cur_decls = mod.decls
        fid = self._file_id(fname)
        lines = mod.lines
        self.version += 1
        poses_append = self.poses.append
        fast_append = self.fast_lines.append
        sidx_append = self.sidx.append
        line_append = self.tline.append
        fast = _FAST_RE.match
        last_key: tuple | None = None
        sid = -1
        for idx in range(start + 1, end):
            raw = lines[idx]
            m = fast(raw)
            if m is not None:
                # the common case: LIN/SLIN/SPL {X .., Y .., Z .., A .., B .., C ..} [C_..]
                key = (m.group(1, 2), self.version)
                if key != last_key:
                    kw, ap = key[0]
                    sid = self._fast_state(kw, ap, None, fid, fname, idx + 1, raw)
                    last_key = key
                poses_append(None)
                fast_append(raw)
                sidx_append(sid)
                line_append(idx + 1)
                continue
            s = _strip_comment(raw)
            if not s:
                continue
            self.statement(mod, proc, s, fname, idx + 1, depth, stack)
        if self.spline is not None and self.spline["file"] == fname and depth == \
                self.spline["depth"]:
            raise InputError("SPLINE without ENDSPLINE", file=fname, line=self.spline["line"])
        self._cur_decls = saved_decls

    def _state(self, kind: int, vel: float, approx: int, fid: int) -> int:
        spl = self.spline
        cdis = self.settings["$APO.CDIS"]
        st = (kind, vel if vel == vel else -1.0, approx, -1 if spl is None else spl["id"],
              self.frame_id, self.ori, fid, -1.0 if cdis is None else cdis)
        k = self.state_of.get(st)
        if k is None:
            k = self.state_of[st] = len(self.states)
            self.states.append(st)
        return k

    def _fast_state(self, kw: str, ap: str | None, w: str | None, fid: int, fname: str,
                    line: int, raw: str) -> int:
        """The state of a target of the fast path (checked as :meth:`_motion` does)."""
        spl = self.spline
        if spl is None:
            if kw == "SPL":
                raise InputError("SPL outside a SPLINE ... ENDSPLINE block", file=fname,
                                 line=line, text=raw.strip())
            if w is not None:
                if kw != "SLIN":
                    raise InputError("WITH is only allowed on spline motions", file=fname,
                                     line=line, text=raw.strip())
                v = self._vel_value(w, fname, line, raw)
            else:
                v = self.vel
        else:
            if kw == "LIN":
                raise InputError("LIN inside a SPLINE block (SPL or SLIN expected)",
                                 file=fname, line=line, text=raw.strip())
            v = self._vel_value(w, fname, line, raw) if w is not None else spl["vel"]
        return self._state(_KIND[kw], v, _APPROX[ap[1:]] if ap else 0, fid)

    def _vel_value(self, text: str, fname: str, line: int, raw: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise InputError("$VEL.CP is not a number", file=fname, line=line,
                             text=raw.strip()) from None
        if not (v > 0 and math.isfinite(v)):
            raise InputError("$VEL.CP must be > 0 m/s", file=fname, line=line,
                             text=raw.strip())
        return v

    def statement(self, mod: _Module, proc: str, s: str, fname: str, line: int, depth: int,
                  stack: tuple) -> None:
        u = s.upper()
        if s.startswith("&"):
            return
        if "{" in s or "}" in s:
            if s.count("{") != s.count("}"):
                raise InputError("unbalanced braces: '{' without '}'"
                                 if s.count("{") > s.count("}") else
                                 "unbalanced braces: '}' without '{'", file=fname,
                                 line=line, text=s)
        word = re.split(r"[\s(=\[{]", u, maxsplit=1)[0]
        # spline blocks
        if word == "SPLINE":
            self._spline_start(s, fname, line, depth)
            return
        if word == "ENDSPLINE":
            self._spline_end(s, fname, line)
            return
        mm = _MOTION_RE.match(s)
        if mm:
            self._motion(mod, mm.group(1).upper(), mm.group(2), s, fname, line)
            return
        if _UNSUPPORTED_MOTION_RE.match(s):
            self.findings.append(KrlFinding(
                "unsupported_motion", f"{word} is not modelled: the path from here on is "
                "not known to the check", fname, line))
            self.note("unknown", fname, line, s)
            return
        if self.spline is not None and not u.startswith("TRIGGER"):
            raise InputError("only SPL, SLIN, SCIRC and TRIGGER are allowed inside a SPLINE "
                             "block", file=fname, line=line, text=s)
        if word == "HALT":
            self.io.append({"what": "HALT", "file": fname, "line": line})
            return
        mw = _WAIT_SEC_RE.match(s)
        if mw:
            self.io.append({"what": "WAIT SEC", "value": float(mw.group(1)), "file": fname,
                            "line": line})
            return
        mb = _BAS_RE.match(s)
        if mb:
            self._bas(mb.group(1).upper(), mb.group(2), s, fname, line)
            return
        ma = _ASSIGN_RE.match(s)
        if ma and word not in _CONTROL_FLOW:
            self._assign(ma.group(1), ma.group(2).strip(), s, fname, line)
            return
        mc = _CALL_RE.match(s)
        if mc and word not in _CONTROL_FLOW and word not in _NOT_MODELLED_WORDS:
            self._call(mod, mc.group(1), mc.group(2), s, fname, line, depth, stack)
            return
        if word in _CONTROL_FLOW or re.match(rf"^{_NAME}:$", s):
            self.note("control_flow", fname, line, s)
            return
        if word in _NOT_MODELLED_WORDS:
            self.note("not_modelled", fname, line, s)
            return
        self.note("unknown", fname, line, s)

    # -- statements -------------------------------------------------------------------
    def _spline_start(self, s: str, fname: str, line: int, depth: int) -> None:
        if self.spline is not None:
            raise InputError("SPLINE inside a SPLINE block", file=fname, line=line, text=s)
        rest = s[len("SPLINE"):].strip()
        vel = self.vel
        if rest:
            vel = self._with(rest, s, fname, line, vel)
        self.spline = {"vel": vel, "line": line, "file": fname, "depth": depth,
                       "first": len(self.poses), "id": self.n_splines}
        self.n_splines += 1
        self.version += 1

    def _spline_end(self, s: str, fname: str, line: int) -> None:
        if self.spline is None:
            raise InputError("ENDSPLINE without SPLINE", file=fname, line=line, text=s)
        rest = s[len("ENDSPLINE"):].strip().upper()
        if rest not in ("", "C_SPL"):
            raise InputError("ENDSPLINE takes only C_SPL", file=fname, line=line, text=s)
        if len(self.poses) == self.spline["first"]:
            raise InputError("a SPLINE block without segments", file=fname,
                             line=self.spline["line"])
        if rest == "C_SPL":
            k = list(self.states[self.sidx[-1]])
            k[2] = _APPROX["C_SPL"]
            st = tuple(k)
            if st not in self.state_of:
                self.state_of[st] = len(self.states)
                self.states.append(st)
            self.sidx[-1] = self.state_of[st]
        self.spline = None
        self.version += 1

    def _with(self, rest: str, s: str, fname: str, line: int, vel: float) -> float:
        """``WITH $VEL.CP = v[, $X = ...]``: the speed (other assignments are listed)."""
        m = re.match(r"^WITH\s+(.*)$", rest, re.I)
        if not m:
            raise InputError("expected WITH after the motion", file=fname, line=line, text=s)
        for part in _split_top(m.group(1)):
            a = _ASSIGN_RE.match(part.strip())
            if not a:
                raise InputError("malformed WITH assignment", file=fname, line=line, text=s)
            var, val = a.group(1).upper(), a.group(2).strip()
            msv = re.match(rf"^SVEL_CP\s*\(\s*({_N})\s*[,)]", val, re.I)  # KSS 8 inline
            if var == "$VEL" and msv:
                vel = self._vel_value(msv.group(1), fname, line, s)  # $VEL = SVEL_CP(v, ...)
            elif var == "$VEL.CP":
                if not _NUM_RE.match(val):
                    self.note("control_flow", fname, line, s)
                    continue
                vel = self._vel_value(val, fname, line, s)
            else:
                self.note("not_modelled", fname, line, f"WITH {part.strip()}")
        return vel

    def _motion(self, mod: _Module, kw: str, rest: str, s: str, fname: str, line: int) -> None:
        kind = _KIND[kw]
        spl = self.spline
        if spl is None and kind == SPL:
            raise InputError("SPL outside a SPLINE ... ENDSPLINE block", file=fname,
                             line=line, text=s)
        if spl is not None and kind in (LIN, PTP, SPTP):
            raise InputError(f"{kw} inside a SPLINE block (SPL or SLIN expected)",
                             file=fname, line=line, text=s)
        rest = rest.strip()
        if not rest:
            raise InputError(f"{kw} without a target", file=fname, line=line, text=s)
        if rest.startswith("{"):
            prefix, comps, tail = parse_aggregate(rest, fname, line)
            pose = pose_from_aggregate(prefix, comps, fname, line, s)
        else:
            mname = re.match(rf"^({_NAME})(.*)$", rest)
            if not mname:
                raise InputError(f"{kw} target is neither a pose nor a name", file=fname,
                                 line=line, text=s)
            name, tail = mname.group(1), mname.group(2)
            if name.upper() in ("$POS_ACT", "$AXIS_ACT", "$POS_ACT_MES"):
                # a motion to where the robot is: no change of the commanded path
                self.note("not_modelled", fname, line, s)
                return
            if name.upper().startswith("$"):
                self.note("control_flow", fname, line, s)
                self.findings.append(KrlFinding(
                    "unknown_target", f"the target {name} is a variable whose value the "
                    "check does not know", fname, line))
                return
            pose = self.lookup(mod, name, fname, line, s)
        tail = tail.strip()
        vel = self.vel if spl is None else spl["vel"]
        approx = 0
        for tok in re.findall(r"\bC_[A-Z]+\b", tail.split("WITH")[0].upper() if tail else ""):
            if tok not in _APPROX:
                raise InputError(f"unknown approximation {tok}", file=fname, line=line,
                                 text=s, expected="C_DIS, C_PTP, C_VEL, C_ORI or C_SPL")
            approx = _APPROX[tok]
        mw = re.search(r"\bWITH\b.*$", tail, re.I)
        if mw:
            if kind in (LIN, PTP):
                raise InputError("WITH is only allowed on spline motions", file=fname,
                                 line=line, text=s)
            vel = self._with(mw.group(0), s, fname, line, vel)
        leftover = re.sub(r"\bWITH\b.*$", "", tail, flags=re.I)
        leftover = re.sub(r"\bC_[A-Z]+\b", "", leftover, flags=re.I).strip()
        if leftover:
            raise InputError(f"unexpected text after the {kw} target", file=fname, line=line,
                             text=s)
        if pose.ext_nonzero and not self.ext_warned:
            self.ext_warned = True
            self.findings.append(KrlFinding(
                "external_axes", "E1..E6 values are ignored (the model has no external axes)",
                fname, line, severity="warning"))
        i = len(self.poses)
        if pose.cart is not None:
            c = pose.cart
            prev = self._last_pose()
            if any(x != x for x in c) and prev is not None and not any(x != x for x in prev):
                c = tuple(p if v != v else v for v, p in zip(c, prev))
            self.poses.append(c)
            if pose.status >= 0 or pose.turn >= 0:
                self.st[i] = (pose.status, pose.turn)
        else:
            a = pose.axes
            if any(x != x for x in a) and (i - 1) in self.axes:
                a = tuple(p if v != v else v for v, p in zip(a, self.axes[i - 1]))
            self.axes[i] = a
            self.poses.append((math.nan,) * 6)
        self.sidx.append(self._state(kind, vel, approx, self._file_id(fname)))
        self.tline.append(line)

    def _last_pose(self) -> tuple | None:
        if not self.poses:
            return None
        p = self.poses[-1]
        if p is None:
            return tuple(float(x) for x in _bulk_numbers(self.fast_lines[-1:]))
        return p

    def _frame_value(self, which: str, val: str, s: str, fname: str, line: int
                     ) -> tuple[np.ndarray | None, str]:
        v = val.strip()
        uv = v.upper().replace(" ", "")
        if uv == "$NULLFRAME":
            return np.eye(4), "$NULLFRAME"
        mi = _INDEX_RE.match(uv)
        if mi and mi.group(1) in ("BASE_DATA", "TOOL_DATA"):
            n = int(mi.group(2))
            table = self.base_data if mi.group(1) == "BASE_DATA" else self.tool_data
            if n in table:
                return table[n], f"{mi.group(1)}[{n}] (given)"
            if None in table:
                return table[None], f"{mi.group(1)}[{n}] (given)"
            return None, f"{mi.group(1)}[{n}]"
        if v.startswith("{"):
            prefix, comps, tail = parse_aggregate(v, fname, line)
            if tail.strip():
                raise InputError(f"text after the {which} frame", file=fname, line=line, text=s)
            pose = pose_from_aggregate(prefix, comps, fname, line, s)
            if pose.cart is None or any(x != x for x in pose.cart):
                raise InputError(f"{which} needs a full frame X, Y, Z, A, B, C", file=fname,
                                 line=line, text=s)
            return _frame_matrix(pose.cart), v
        self.note("control_flow", fname, line, s)
        return None, v

    def _assign(self, var: str, val: str, s: str, fname: str, line: int) -> None:
        uvar = var.upper().replace(" ", "")
        if uvar in ("$BASE", "$TOOL"):
            T, text = self._frame_value(uvar, val, s, fname, line)
            if uvar == "$BASE":
                self.base, self.base_text, self.base_where = T, text, f"{fname}:{line}"
                self.base_set = True
            else:
                self.tool, self.tool_text, self.tool_where = T, text, f"{fname}:{line}"
                self.tool_set = True
            self._new_frame()
            return
        mi = _INDEX_RE.match(uvar)
        if mi and mi.group(1) in ("BASE_DATA", "TOOL_DATA") and val.strip().startswith("{"):
            T, _ = self._frame_value(mi.group(1), val, s, fname, line)
            (self.base_data if mi.group(1) == "BASE_DATA" else self.tool_data)[
                int(mi.group(2))] = T
            return
        if uvar == "$VEL.CP":
            if _NUM_RE.match(val):
                self.vel = self._vel_value(val, fname, line, s)
                self.version += 1
            else:
                self.note("control_flow", fname, line, s)
            return
        if uvar == "$LOAD":
            if val.strip().startswith("{"):
                _, comps, _ = parse_aggregate(val, fname, line)
                if "M" not in comps or not isinstance(comps["M"], float):
                    raise InputError("$LOAD needs a mass M", file=fname, line=line, text=s)
                cm = comps.get("CM", {})
                self.load = {"mass_kg": comps["M"],
                             "cm_mm": [float(cm.get(k, 0.0)) for k in ("X", "Y", "Z")]
                             if isinstance(cm, dict) else None,
                             "text": val, "where": f"{fname}:{line}"}
            else:
                self.load = {"mass_kg": None, "cm_mm": None, "text": val,
                             "where": f"{fname}:{line}"}
            return
        if uvar == "FDAT_ACT":
            self._fdat(mod_decls=self._cur_decls, val=val, s=s, fname=fname, line=line)
            return
        if uvar in ("$APO.CDIS", "$ADVANCE"):
            if not _NUM_RE.match(val):
                self.note("control_flow", fname, line, s)
                return
            x = float(val)
            if x < 0 or (uvar == "$ADVANCE" and (x != int(x) or x > 5)):
                raise InputError(f"{var} value out of range", file=fname, line=line, text=s,
                                 expected=">= 0" if uvar == "$APO.CDIS" else "0..5")
            self.settings[uvar] = x if uvar == "$APO.CDIS" else int(x)
            self.version += 1
            return
        if uvar in ("$ORI_TYPE", "$IPO_MODE"):
            v = val.strip().upper()
            allowed = ("#VAR", "#CONSTANT", "#JOINT") if uvar == "$ORI_TYPE" else \
                ("#BASE", "#TCP")
            if v not in allowed:
                raise InputError(f"{var} must be one of {', '.join(allowed)}", file=fname,
                                 line=line, text=s)
            self.settings[uvar] = v
            if uvar == "$ORI_TYPE":
                self.ori = allowed.index(v)
                self.version += 1
            elif v == "#TCP":
                self.findings.append(KrlFinding(
                    "ipo_mode", "$IPO_MODE = #TCP (a fixed tool, the workpiece on the "
                    "flange) is not modelled: the check assumes #BASE", fname, line))
            return
        if mi and mi.group(1) in ("$OUT", "$ANOUT"):
            self.io.append({"what": f"{mi.group(1)}[{mi.group(2)}]", "value": val.strip(),
                            "file": fname, "line": line})
            return
        if any(uvar.startswith(p) for p in _NOT_MODELLED_VARS) or \
                any(uvar.startswith(p) for p in _NOT_MODELLED_NAMES):
            self.note("not_modelled", fname, line, s)
            return
        if uvar.startswith("$"):
            self.note("unknown", fname, line, s)
            return
        # a user variable
        self.note("control_flow", fname, line, s)

    def _bas(self, cmd: str, arg: str | None, s: str, fname: str, line: int) -> None:
        if cmd == "VEL_CP" and arg and _NUM_RE.match(arg.strip()):
            self.vel = self._vel_value(arg.strip(), fname, line, s)
            self.version += 1
            return
        if cmd == "VEL_PTP" and arg and _NUM_RE.match(arg.strip()):
            self.settings["ptp_vel_percent"] = float(arg)
            return
        num = float(arg) if arg and _NUM_RE.match(arg.strip()) else None
        if cmd in ("TOOL", "BASE"):
            if num is None or num != int(num) or num < 0:
                self.note("control_flow", fname, line, s)
                self._set_frames(None if cmd == "BASE" else -1, None if cmd == "TOOL" else -1,
                                 f"BAS (#{cmd}, {arg})", fname, line)
                return
            n = int(num)
            self._set_frames(n if cmd == "BASE" else -1, n if cmd == "TOOL" else -1,
                             f"BAS (#{cmd}, {n})", fname, line)
            return
        if cmd in ("FRAMES", "PTP_PARAMS", "CP_PARAMS"):
            # BAS (#FRAMES), and #PTP_PARAMS / #CP_PARAMS (which call it): the tool and base
            # numbers of FDAT_ACT
            if self.fdat is None:
                self._set_frames(None, None, f"BAS (#{cmd}) with an unknown FDAT_ACT", fname,
                                 line)
            else:
                t, b, ipo, src = self.fdat
                self._set_frames(b, t, f"BAS (#{cmd}) with {src}", fname, line)
                if ipo == "#TCP":
                    self.findings.append(KrlFinding(
                        "ipo_mode", "IPO_FRAME #TCP (a fixed tool, the workpiece on the flange) "
                        "is not modelled: the check assumes #BASE", fname, line))
            if cmd == "CP_PARAMS" and num is not None:
                self.vel = self._vel_value(arg.strip(), fname, line, s)
                self.version += 1
            elif cmd == "PTP_PARAMS" and num is not None:
                self.settings["ptp_vel_percent"] = num
            return
        self.note("not_modelled", fname, line, s)

    def _set_frames(self, base_no: int | None, tool_no: int | None, how: str, fname: str,
                    line: int) -> None:
        """$BASE/$TOOL from a tool or base number (BAS): 0 is the flange / $WORLD (taken as
        the robot base, $ROBROOT = $WORLD), n the controller's BASE_DATA[n]/TOOL_DATA[n];
        None: unknown; -1: unchanged."""
        where = f"{fname}:{line}"
        for which, no in (("BASE", base_no), ("TOOL", tool_no)):
            if no == -1:
                continue
            table = self.base_data if which == "BASE" else self.tool_data
            if no is None:
                T, text = None, how
            elif no == 0:
                T, text = np.eye(4), f"{how}: " + ("$WORLD (the robot base)" if which == "BASE"
                                                     else "the flange")
            elif no in table or None in table:
                T, text = table.get(no, table.get(None)), f"{how}: {which}_DATA[{no}] (given)"
            else:
                T, text = None, f"{how}: {which}_DATA[{no}]"
            if which == "BASE":
                self.base, self.base_text, self.base_where, self.base_set = T, text, where, True
            else:
                self.tool, self.tool_text, self.tool_where, self.tool_set = T, text, where, True
        self._new_frame()

    def _fdat(self, mod_decls: dict, val: str, s: str, fname: str, line: int) -> None:
        """``FDAT_ACT = {TOOL_NO t, BASE_NO b, IPO_FRAME #BASE}`` or ``= NAME`` (an FDAT of
        the .dat): the numbers the next BAS (#FRAMES) loads."""
        v = val.strip()
        comps = None
        if v.startswith("{"):
            _, comps, _ = parse_aggregate(v, fname, line)
            src = "FDAT_ACT"
        elif re.match(rf"^{_NAME}$", v) and v.upper() in mod_decls and \
                isinstance(mod_decls[v.upper()][0], dict):
            comps = mod_decls[v.upper()][0]
            src = f"FDAT_ACT = {v}"
        if comps is None:
            self.fdat = None
            self.note("control_flow", fname, line, s)
            return
        t, b = comps.get("TOOL_NO"), comps.get("BASE_NO")
        if not (isinstance(t, float) and isinstance(b, float) and t >= 0 and b >= 0
                and t == int(t) and b == int(b)):
            raise InputError("FDAT_ACT needs TOOL_NO and BASE_NO (integers >= 0)", file=fname,
                             line=line, text=s)
        ipo = comps.get("IPO_FRAME", "#BASE")
        self.fdat = (int(t), int(b), str(ipo).upper(), src)
        self.note("not_modelled", fname, line, s)  # the numbers are used by BAS (#FRAMES)

    def _call(self, mod: _Module, name: str, args: str, s: str, fname: str, line: int,
              depth: int, stack: tuple) -> None:
        key = name.upper()
        if key in mod.defs:
            target_mod, proc = mod, key
        elif f"{key}.SRC" in self.entries:
            target_mod = self.module(name, fname, line)
            proc = target_mod.main
            if proc != key:
                raise InputError(f"{name}.src defines {proc}, not {name}",
                                 file=target_mod.src_name)
        else:
            self.note("unknown", fname, line, s)  # e.g. IR_STOPM, a technology package
            return
        if (target_mod.name, proc) in stack:
            raise InputError(f"recursive call of {name}", file=fname, line=line, text=s)
        if args.strip():
            self.note("control_flow", fname, line, s)
        self.calls.append(f"{target_mod.src_name}:{proc}")
        self.run_program(target_mod, proc, depth + 1, stack + ((target_mod.name, proc),))


def _split_top(text: str) -> list[str]:
    """``text`` split at the commas outside parentheses and braces."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "({":
            depth += 1
        elif ch in ")}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return out


def _bulk_numbers(lines: list[str]) -> np.ndarray:
    """The numbers of fast-path motion lines (already matched by ``_FAST_RE``) in one pass:
    the letters and punctuation become blanks and numpy parses the rest."""
    text = " ".join(lines).translate(_NOT_NUMBER)
    a = np.array(text.split(), dtype=np.float64) if len(lines) < 8 else \
        np.fromstring(text, dtype=np.float64, sep=" ")
    if a.size != 6 * len(lines):  # cannot happen for lines that matched; a bug if it does
        raise RuntimeError(f"{a.size} numbers in {len(lines)} motion lines")
    return a


def read_krl_program(src_path: str | Path, *, base_data: Mapping[int, tuple] | None = None,
                     tool_data: Mapping[int, tuple] | None = None) -> KrlProgram:
    """Read and interpret ``NAME.src`` (with ``NAME.dat`` and the sub-programs it calls).

    ``base_data`` / ``tool_data``: ``{n: (X, Y, Z, A, B, C)}`` for the ``BASE_DATA[n]`` /
    ``TOOL_DATA[n]`` the program uses (the controller's, which a program does not hold);
    the key ``None`` stands for every index not given on its own.
    """
    p = Path(src_path)
    if p.suffix.lower() != ".src":
        raise InputError("a KRL program is a .src file", file=str(p))
    if not p.is_file():
        raise InputError("no such file", file=str(p))
    r = _Reader(p.parent, base_data, tool_data)
    r.entries.setdefault(p.name.upper(), p)
    mod = r.module(p.stem)
    r.run_program(mod, mod.main, 0, ((mod.name, mod.main),))
    if r.spline is not None:
        raise InputError("SPLINE without ENDSPLINE", file=r.spline["file"],
                         line=r.spline["line"])
    n = len(r.poses)
    xyzabc = np.array([(math.nan,) * 6 if q is None else q for q in r.poses],
                      dtype=np.float64).reshape(n, 6)
    fast = np.flatnonzero(np.array([q is None for q in r.poses], dtype=bool))
    if len(fast):
        xyzabc[fast] = _bulk_numbers(r.fast_lines).reshape(-1, 6)
    states = np.array(r.states, dtype=np.float64).reshape(-1, 8)
    meta = states[np.array(r.sidx, dtype=np.int64)] if n else np.zeros((0, 8))
    # blocks: each target outside a spline block is one; a spline block is one
    spl_id = meta[:, 3]
    new_block = (spl_id < 0) | np.r_[True, spl_id[1:] != spl_id[:-1]] if n else \
        np.zeros(0, dtype=bool)
    block = np.cumsum(new_block) - 1
    axes = np.full((n, 6), np.nan)
    for i, a in r.axes.items():
        axes[i] = a
    status = np.full(n, -1, dtype=np.int64)
    turn = np.full(n, -1, dtype=np.int64)
    for i, (s, t) in r.st.items():
        status[i], turn[i] = s, t
    findings = list(r.findings)
    for cat, kind, what in (
            ("unknown", "unknown_statements", "statements the controller model does not "
             "know (listed with file and line); their effect is not checked"),
            ("control_flow", "control_flow", "statements with variables or control flow: the "
             "check runs the program once, statement by statement in order, and does not "
             "evaluate them")):
        sel = [nt for nt in r.notes if nt.category == cat]
        if sel:
            findings.append(KrlFinding(kind, f"{len(sel)} {what}", sel[0].file, sel[0].line,
                                       "warning"))
    if not n:
        findings.append(KrlFinding("no_motion", "the program commands no motion", r.files[0],
                                   None, "warning"))
    # KRL's default before any $BASE/$TOOL is $NULLFRAME; a program that never sets them
    # is checked with the flange as its TCP, which is worth saying
    if n and not r.tool_set:
        findings.append(KrlFinding("tool_not_set", "the program never sets $TOOL: the "
                                   "controller's current tool applies; checked with "
                                   "$NULLFRAME (the flange)", r.files[0], None, "warning"))
    if n and not r.base_set:
        findings.append(KrlFinding("base_not_set", "the program never sets $BASE: the "
                                   "controller's current base applies; checked with "
                                   "$NULLFRAME (the robot base)", r.files[0], None, "warning"))
    return KrlProgram(
        name=mod.name, files=tuple(r.files), kind=meta[:, 0].astype(np.int8),
        xyzabc=xyzabc, axes_deg=axes, status=status, turn=turn,
        vel_m_s=np.where(meta[:, 1] > 0, meta[:, 1], np.nan),
        approximation=meta[:, 2].astype(np.int8), block=block.astype(np.int64),
        frame=meta[:, 4].astype(np.int64), ori_type=meta[:, 5].astype(np.int8),
        file=meta[:, 6].astype(np.int64), line=np.array(r.tline, dtype=np.int64),
        apo_cdis_mm=np.where(meta[:, 7] >= 0, meta[:, 7], np.nan),
        frames=tuple(r.frames), notes=tuple(r.notes), findings=tuple(findings),
        settings=dict(r.settings), io=tuple(r.io), load=r.load, calls=tuple(r.calls))


# ----------------------------------------------------------------------------------------
# the check: inverse kinematics along the motion, with the controller's rules
# ----------------------------------------------------------------------------------------

_JUMP_RAD = 0.35
"""The largest axis change between two consecutive checked poses that the tracking takes
as continuous without looking closer (with ``max_step_mm`` 1 mm a pose away from
singularities moves its axes by a few mrad)."""


def _track(robot, track_ik, T: np.ndarray, start: np.ndarray, chunk: int = 256
           ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Axes along a CP motion (poses ``T`` (k, 4, 4)) reached continuously from ``start``:
    ``track_ik`` on chunks of poses, each from the last solution before it; a chunk whose
    solutions jump (by more than :data:`_JUMP_RAD` between neighbours) is solved again in
    smaller chunks, down to one pose from the previous solution (then a jump is the robot's:
    the path crosses a singularity, which ``check_path`` reports). The motion stops at the
    first pose without a solution, as the controller's does: the poses after it are not
    reached."""
    k = len(T)
    axes = np.zeros((k, 6))
    ok = np.zeros(k, dtype=bool)
    reasons: dict[int, str] = {}
    prev = np.asarray(start, dtype=np.float64)
    pos, size = 0, chunk
    while pos < k:
        hi = min(k, pos + size)
        ik = track_ik(robot, T[pos:hi], np.repeat(prev[None], hi - pos, axis=0))
        a = ik.axes_rad
        step = np.abs(np.diff(np.vstack([prev[None], a]), axis=0)).max(axis=1)
        unreach = np.flatnonzero(~ik.reachable)
        u = int(unreach[0]) if len(unreach) else hi - pos
        jump = np.flatnonzero(step[:u] > _JUMP_RAD)
        if len(jump) and size > 1:
            good_n = int(jump[0])
            if good_n:
                axes[pos:pos + good_n], ok[pos:pos + good_n] = a[:good_n], True
                prev = a[good_n - 1]
                pos += good_n
            size = max(1, size // 8)
            continue
        axes[pos:pos + u], ok[pos:pos + u] = a[:u], True
        if u < hi - pos:
            reasons[pos + u] = ik.reasons.get(u, "no inverse kinematics solution")
            for j in range(pos + u + 1, k):
                reasons[j] = "not reached: the motion stops at the unreachable pose before"
            break
        prev = a[-1]
        pos = hi
        size = min(chunk, size * 4)
    return axes, ok, reasons


@dataclass(frozen=True)
class KrlCheck:
    """The check of a :class:`KrlProgram` on the robot model.

    Per target: ``xyzabc`` (the pose in its ``$BASE`` with the components the program left
    open filled in, and the Cartesian pose of axis targets; NaN where a frame is unknown),
    ``axes_deg`` (A1..A6 the controller would take; NaN where not reachable or not known),
    ``status``/``turn`` (-1 there), ``reachable``. ``findings`` include the reader's.
    ``samples``: poses checked (targets and inner samples of long CP segments);
    ``blocks``: the block-time summary; ``speeds``: the joint-speed summary."""

    program: KrlProgram
    xyzabc: np.ndarray
    axes_deg: np.ndarray
    status: np.ndarray
    turn: np.ndarray
    reachable: np.ndarray
    findings: tuple[KrlFinding, ...]
    samples: int
    blocks: dict
    speeds: dict
    max_step_mm: float
    ipo_cycle_s: float

    @property
    def errors(self) -> list[KrlFinding]:
        return [f for f in self.findings if f.severity == "error"]


def _transforms(xyzabc: np.ndarray) -> np.ndarray:
    """(n, 4, 4) of KUKA frames (n, 6): X, Y, Z mm and A, B, C deg (RotZ(A) RotY(B) RotX(C))."""
    from scipy.spatial.transform import Rotation
    n = len(xyzabc)
    T = np.zeros((n, 4, 4))
    T[:, 3, 3] = 1.0
    if n:
        T[:, :3, :3] = Rotation.from_euler("ZYX", xyzabc[:, 3:], degrees=True).as_matrix()
        T[:, :3, 3] = xyzabc[:, :3]
    return T


def _xyzabc(T: np.ndarray) -> np.ndarray:
    """KUKA X, Y, Z, A, B, C of (n, 4, 4) transforms (A, C in (-180, 180], B in
    [-90, 90]; robomill.rotations' convention at B = +-90 deg: A = 0)."""
    from robomill.rotations import abc_deg_from_matrix
    out = np.empty((len(T), 6))
    out[:, :3] = T[:, :3, 3]
    for i in range(len(T)):
        out[i, 3:] = abc_deg_from_matrix(T[i, :3, :3])
    return out


_SAMPLE_RE = re.compile(r"sample (\d+)")


def check_krl_program(robot, prog: KrlProgram, limits=None, *, max_step_mm: float = 1.0,
                      max_step_deg: float = 1.0, ipo_cycle_s: float = IPO_CYCLE_S,
                      max_listed: int = 20) -> KrlCheck:
    """Run the program's motion on ``robot`` (module doc, step 2) and check it.

    ``limits``: :class:`robomill.compensate.SafetyLimits` (default: its defaults);
    ``max_step_mm`` / ``max_step_deg``: the longest step between two checked poses of a CP
    segment; ``ipo_cycle_s``: the interpolation cycle the block times are compared with;
    ``max_listed``: the most findings of one kind listed one by one (the rest summed up)."""
    from robomill.compensate import PathIK, SafetyLimits, check_path, log_rotation, track_ik
    from robomill.robot import solve_ik
    from scipy.spatial.transform import Rotation

    if limits is None:
        limits = SafetyLimits()
    if not (max_step_mm > 0 and max_step_deg > 0 and ipo_cycle_s > 0):
        raise ValueError("max_step_mm, max_step_deg and ipo_cycle_s must be > 0")
    n = len(prog)
    findings: list[KrlFinding] = list(prog.findings)
    files = prog.files

    def at(i: int) -> tuple[str, int]:
        return files[int(prog.file[i])], int(prog.line[i])

    model_tool = robot.kuka_flange_T_tool()
    nframes = len(prog.frames)
    B = np.array([f.base if f.base is not None else np.full((4, 4), np.nan)
                  for f in prog.frames]).reshape(nframes, 4, 4)
    Tt = np.array([f.tool if f.tool is not None else np.full((4, 4), np.nan)
                   for f in prog.frames]).reshape(nframes, 4, 4)
    known = np.array([f.base is not None and f.tool is not None for f in prog.frames])
    # tool_to_model: from the program's TCP to the model's TCP, inv($TOOL) @ model tool
    with np.errstate(invalid="ignore"):
        tool_to_model = np.array([np.linalg.inv(Tt[k]) @ model_tool if known[k]
                                  else np.full((4, 4), np.nan) for k in range(nframes)])
    fr = prog.frame
    frame_ok = known[fr] if n else np.zeros(0, dtype=bool)
    reported_frames: set[int] = set()
    for i in np.flatnonzero(~frame_ok):
        k = int(fr[i])
        if k in reported_frames:
            continue
        reported_frames.add(k)
        f = prog.frames[k]
        what = []
        if f.base is None:
            what.append(f"$BASE ({f.base_text}, {f.base_where})")
        if f.tool is None:
            what.append(f"$TOOL ({f.tool_text}, {f.tool_where})")
        fl, ln = at(i)
        findings.append(KrlFinding(
            "frame_unknown", f"{' and '.join(what)} not known to the check: the motion from "
            "here is not checked; give the frame with --base/--tool", fl, ln))

    # -- the program TCP in the world (robot base) at every target ------------------------
    xyz = prog.xyzabc.copy()
    W = np.full((n, 4, 4), np.nan)           # world_T_program_tcp
    axes_given = np.all(np.isfinite(prog.axes_deg), axis=1)
    cart_full = np.all(np.isfinite(xyz), axis=1)
    sel = cart_full & frame_ok
    if sel.any():
        W[sel] = B[fr[sel]] @ _transforms(xyz[sel])
    if axes_given.any():
        q = robot.q_from_axes(np.radians(prog.axes_deg[axes_given]))
        Wm = robot.fk_batch(q)                # world_T_model_tcp
        with np.errstate(invalid="ignore"):
            W[axes_given] = Wm @ np.linalg.inv(tool_to_model[fr[axes_given]])
    # targets that leave components to the current position, $ORI_TYPE = #CONSTANT
    kind = prog.kind
    is_cp = ~np.isin(kind, _JOINT_KINDS)
    invB = np.array([np.linalg.inv(b) if np.all(np.isfinite(b)) else np.full((4, 4), np.nan)
                     for b in B]).reshape(nframes, 4, 4)
    todo = np.flatnonzero((~cart_full & ~axes_given) | (is_cp & (prog.ori_type == 1)))
    for i in todo:
        if i == 0 or not np.all(np.isfinite(W[i - 1])) or not frame_ok[i]:
            if not cart_full[i] and not axes_given[i]:
                fl, ln = at(i)
                raise InputError("the target leaves components to the current position, "
                                 "which is not known here", file=fl, line=ln,
                                 expected="a full pose (X, Y, Z, A, B, C or A1..A6)")
            continue
        cur = (invB[fr[i]] @ W[i - 1])         # the current pose in this target's base
        if axes_given[i]:
            continue
        if not cart_full[i]:
            if np.any(np.isnan(prog.axes_deg[i])) and not np.all(np.isnan(prog.axes_deg[i])):
                fl, ln = at(i)
                raise InputError("partial axis targets after a Cartesian one are not "
                                 "supported", file=fl, line=ln)
            prev_x = _xyzabc(cur[None])[0]
            xyz[i] = np.where(np.isfinite(xyz[i]), xyz[i], prev_x)
        T = _transforms(xyz[i][None])[0]
        if is_cp[i] and prog.ori_type[i] == 1:
            T[:3, :3] = cur[:3, :3]           # #CONSTANT: the orientation is kept
        W[i] = B[fr[i]] @ T
    good = np.all(np.isfinite(W.reshape(n, 16)), axis=1) if n else np.zeros(0, dtype=bool)
    # the resolved pose of every target in its base (axis targets, filled components)
    res = np.full((n, 6), np.nan)
    gi = np.flatnonzero(good)
    if len(gi):
        exact = cart_full[gi] & ~(is_cp[gi] & (prog.ori_type[gi] == 1))
        res[gi[exact]] = xyz[gi[exact]]       # as printed where the program gave it
        rest = gi[~exact]
        if len(rest):
            res[rest] = _xyzabc(invB[fr[rest]] @ W[rest])

    # -- samples: the targets and inner poses of long CP segments --------------------------
    seg_len = np.zeros(n)
    seg_ang = np.zeros(n)
    prev_ok = np.r_[False, good[:-1] & good[1:]] if n else np.zeros(0, dtype=bool)
    if n > 1:
        seg_len[1:] = np.linalg.norm(W[1:, :3, 3] - W[:-1, :3, 3], axis=1)
        with np.errstate(invalid="ignore"):
            rel = np.transpose(W[:-1, :3, :3], (0, 2, 1)) @ W[1:, :3, :3]
        relv = np.where(np.isfinite(rel), rel, 0.0)
        seg_ang[1:] = np.linalg.norm(log_rotation(relv), axis=1)
        del rel, relv  # (n, 3, 3) each: not held through the tracking below
        seg_len[~prev_ok] = 0.0
        seg_ang[~prev_ok] = 0.0
    n_inner = np.where(is_cp & prev_ok, np.maximum(
        np.ceil(np.maximum(seg_len / max_step_mm, np.degrees(seg_ang) / max_step_deg)) - 1,
        0), 0).astype(np.int64)
    m = n + int(n_inner.sum())
    owner = np.repeat(np.arange(n), n_inner + 1)
    # position of each sample within its segment: inner samples k/(n_inner+1), target 1
    start_of = np.cumsum(np.r_[0, n_inner[:-1] + 1]) if n else np.zeros(0, dtype=np.int64)
    rank = np.arange(m) - np.repeat(start_of, n_inner + 1) + 1
    frac = rank / np.repeat(n_inner + 1, n_inner + 1)
    is_target = rank == np.repeat(n_inner + 1, n_inner + 1)
    S = np.full((m, 4, 4), np.nan)
    S[is_target] = W
    inner = np.flatnonzero(~is_target)
    if len(inner):
        o = owner[inner]
        a, b = W[o - 1], W[o]
        t = frac[inner]
        S[inner] = 0.0
        S[inner, 3, 3] = 1.0
        S[inner, :3, 3] = a[:, :3, 3] + t[:, None] * (b[:, :3, 3] - a[:, :3, 3])
        w = log_rotation(np.transpose(a[:, :3, :3], (0, 2, 1)) @ b[:, :3, :3])
        S[inner, :3, :3] = a[:, :3, :3] @ Rotation.from_rotvec(w * t[:, None]).as_matrix()
        del a, b, w
    sample_ok = good[owner] if m else np.zeros(0, dtype=bool)
    Tm = np.full((m, 4, 4), np.nan)          # world_T_model_tcp of every sample
    if sample_ok.any():
        Tm[sample_ok] = S[sample_ok] @ tool_to_model[fr[owner[sample_ok]]]
    p_cmd = S[:, :3, 3].copy()  # the program TCP of every sample; the poses go here
    del S, W

    # -- configurations: PTP by S and T, CP continuously ---------------------------------
    axes = np.full((m, 6), np.nan)
    reach = np.zeros(m, dtype=bool)
    reasons: dict[int, str] = {}
    target_sample = np.flatnonzero(is_target)   # sample index of each target
    prev_axes: np.ndarray | None = None
    prev_status: int | None = None
    i = 0
    while i < n:
        j0 = target_sample[i]
        # a run: a PTP (or the first target) and the CP targets after it
        k = i + 1
        while k < n and is_cp[k]:
            k += 1
        run = np.arange(j0, target_sample[k - 1] + 1)
        if not good[i]:
            i = k
            prev_axes = None
            continue
        start_ok = True
        if kind[i] in _JOINT_KINDS or prev_axes is None:
            a0, why, prev_status = _ptp_axes(robot, solve_ik, prog, i, Tm[j0], prev_axes,
                                             prev_status, findings, at)
            if a0 is None:
                reasons[int(j0)] = why
                start_ok = False
            else:
                axes[j0], reach[j0] = a0, True
                prev_axes = a0
            cp = run[1:]
        else:
            cp = run
        if len(cp) and prev_axes is not None:
            cp_ok = cp[sample_ok[cp]]
            a_cp, r_cp, why_cp = _track(robot, track_ik, Tm[cp_ok], prev_axes)
            axes[cp_ok] = a_cp
            reach[cp_ok] = r_cp
            for jj, why in why_cp.items():
                reasons[int(cp_ok[jj])] = why
            last = np.flatnonzero(r_cp)
            if len(last):
                prev_axes = a_cp[last[-1]]
        elif len(cp) and not start_ok:
            for jj in cp:
                reasons[int(jj)] = "the motion starts from an unreachable pose"
        i = k

    # -- the checks of robomill.compensate, one run (PTP + CP motions) at a time ---------
    vel = prog.vel_m_s
    group = np.zeros(n, dtype=np.int64)         # feed groups: messages are grouped by them
    if n > 1:
        change = (prog.file[1:] != prog.file[:-1]) | (is_cp[1:] != is_cp[:-1]) | \
            ~((vel[1:] == vel[:-1]) | (np.isnan(vel[1:]) & np.isnan(vel[:-1])))
        group[1:] = np.cumsum(change)
    key = group[owner] if m else np.zeros(0, dtype=np.int64)
    vel_mm = np.where(is_cp[owner], 1000.0 * vel[owner], np.inf) if m else np.zeros(0)
    run_start = np.flatnonzero(~is_cp) if n else np.zeros(0, dtype=np.int64)
    bounds = [int(target_sample[r]) for r in run_start] + [m]
    if not bounds or bounds[0] != 0:
        bounds = [0] + bounds
    ratio_max, ratio_at = 0.0, -1
    status_s = np.full(m, -1, dtype=np.int64)
    turn_s = np.full(m, -1, dtype=np.int64)
    max_speed = robot.description.axes_max_speed_rad_s * limits.speed_fraction
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        idx = np.arange(lo, hi)
        idx = idx[sample_ok[idx]]
        if not len(idx):
            continue
        sub_reasons = {jj: reasons[int(g)] for jj, g in enumerate(idx) if int(g) in reasons}
        ik = PathIK(np.where(reach[idx][:, None], axes[idx], 0.0), reach[idx], sub_reasons)
        fs, pm = check_path(robot, ik, key[idx], vel_mm[idx], p_cmd[idx], limits,
                            sample_index=idx)
        status_s[idx], turn_s[idx] = pm.status, pm.turn
        for f in fs:
            ms = _SAMPLE_RE.search(f.message)
            tgt = int(owner[int(ms.group(1))]) if ms else int(owner[idx[0]])
            if f.kind.endswith("_singularity") and not is_cp[tgt]:
                # a joint-interpolated motion (PTP) may end in or pass a singular pose, e.g.
                # KUKA's HOME with A5 = 0; only Cartesian motion is affected by one
                continue
            fl, ln = at(tgt)
            # the message names the file and line of the target: no sample numbers
            msg = re.sub(r"(,? first sample \d+| at sample \d+)", "",
                         f.message.replace("compensated poses", "poses"))
            findings.append(KrlFinding(f.kind, msg, fl, ln, f.severity))
        # the joint speed the programmed $VEL.CP needs, against the axes' maximum
        if len(idx) > 1:
            both = reach[idx][1:] & reach[idx][:-1] & is_cp[owner[idx[1:]]]
            d = np.linalg.norm(np.diff(p_cmd[idx], axis=0), axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                dt = d / vel_mm[idx[1:]]
                rr = (np.abs(np.diff(axes[idx], axis=0)) / max_speed).max(axis=1) / dt
            rr = np.where(both & (dt > 0) & np.isfinite(rr), rr, 0.0)
            if len(rr) and rr.max() > ratio_max:
                ratio_max = float(rr.max())
                ratio_at = int(owner[idx[1 + int(np.argmax(rr))]])
    speeds = {"joint_speed_ratio_max": ratio_max}
    if ratio_at >= 0:
        v = float(vel[ratio_at])
        fl, ln = at(ratio_at)
        speeds.update({"at": f"{fl}:{ln}", "vel_cp_m_s": v,
                       "vel_cp_achievable_m_s": v / ratio_max if ratio_max > 1 else v})

    # -- block times against the interpolation cycle -------------------------------------
    blocks = _block_times(prog, is_cp, good, seg_len, seg_ang, ipo_cycle_s, findings, at,
                          max_listed)
    _approximation(prog, is_cp, seg_len, findings, at)
    _load_check(robot, prog, findings)

    # -- per target results ----------------------------------------------------------------
    ax_t = axes[target_sample] if n else np.zeros((0, 6))
    rt = reach[target_sample] if n else np.zeros(0, dtype=bool)
    st = np.where(rt, status_s[target_sample], -1) if n else np.zeros(0, dtype=np.int64)
    tu = np.where(rt, turn_s[target_sample], -1) if n else np.zeros(0, dtype=np.int64)
    order = {"error": 0, "warning": 1}
    findings.sort(key=lambda f: (order.get(f.severity, 2), f.file or "", f.line or 0, f.kind))
    return KrlCheck(prog, res, np.where(rt[:, None], np.degrees(ax_t), np.nan), st, tu, rt,
                    tuple(findings), m, blocks, speeds, float(max_step_mm), float(ipo_cycle_s))


def _ptp_axes(robot, solve_ik, prog: KrlProgram, i: int, T: np.ndarray,
              prev_axes: np.ndarray | None, prev_status: int | None, findings: list,
              at) -> tuple[np.ndarray | None, str, int | None]:
    """The axes a PTP (or the first motion) ends at: its axis target, or the solution with
    its programmed S and T; without S and T, the one with the current Status nearest to the
    current axes (the shortest motion); with neither, the one with the largest joint-limit
    margin (and a finding: the start configuration is not programmed)."""
    from robomill.robot import status_turn
    fl, ln = at(i)
    if np.all(np.isfinite(prog.axes_deg[i])):
        a = np.radians(prog.axes_deg[i])
        return a, "", status_turn(robot, a)[0]
    res = solve_ik(robot, T)
    sols = list(res.solutions)
    if not sols:
        return None, res.reason or "no inverse kinematics solution", prev_status
    s, t = int(prog.status[i]), int(prog.turn[i])
    is_cp = prog.kind[i] not in _JOINT_KINDS
    if is_cp:
        findings.append(KrlFinding(
            "no_start_configuration", f"the first motion is a {KIND_NAMES[prog.kind[i]]}: the "
            "configuration the robot starts in is not programmed (program a PTP with S and T "
            "or to axis angles first); checked with the solution of the largest joint-limit "
            "margin", fl, ln))
        s = t = -1
    pick = sols
    if s >= 0:
        pick = [x for x in sols if x.status == s and (t < 0 or x.turn == t)]
        if not pick:
            have = ", ".join(sorted({f"S {x.status} T {x.turn}" for x in sols}))
            findings.append(KrlFinding(
                "start_configuration", f"no solution with S {s}" + (f", T {t}" if t >= 0 else "")
                + f" within the joint limits (there are {have})", fl, ln))
            return None, f"no solution with S {s}, T {t}", prev_status
    elif prev_status is not None and not is_cp:
        same = [x for x in sols if x.status == prev_status]
        pick = same or sols
        if not same:
            findings.append(KrlFinding(
                "configuration_change", f"the PTP has no S: the controller keeps Status "
                f"{prev_status}, which has no solution here", fl, ln))
            return None, f"no solution with Status {prev_status}", prev_status
    elif not is_cp:
        findings.append(KrlFinding(
            "no_start_configuration", "the first PTP has no S and T: the controller keeps the "
            "Status the robot has, which the check does not know; checked with the solution "
            "of the largest joint-limit margin", fl, ln, "warning"))
    if prev_axes is not None and (s >= 0 or prev_status is not None):
        best = min(pick, key=lambda x: float(np.abs(x.axes_rad - prev_axes).max()))
    else:
        best = max(pick, key=lambda x: float(x.limit_margin_rad.min()))
    return best.axes_rad, "", best.status


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[lo, hi) of the runs of True in ``mask``."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _block_times(prog: KrlProgram, is_cp: np.ndarray, good: np.ndarray, seg_len: np.ndarray,
                 seg_ang: np.ndarray, cycle: float, findings: list, at,
                 max_listed: int) -> dict:
    """Each CP block's time at its programmed speed (a LIN or SLIN: its segment; a SPLINE
    block: the sum of its segments) against the interpolation cycle."""
    n = len(prog)
    out = {"ipo_cycle_s": cycle, "cp_blocks": 0, "short_blocks": 0,
           "reorientation_blocks": 0, "zero_blocks": 0, "spline_blocks": 0,
           "shortest_s": None, "shortest_at": None}
    if not n:
        return out
    sel = np.flatnonzero(is_cp & good & np.r_[False, good[:-1]])
    if not len(sel):
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        seg_t = seg_len[sel] / (1000.0 * prog.vel_m_s[sel])
    blk = prog.block[sel]
    ub, first = np.unique(blk, return_index=True)
    t = np.add.reduceat(np.nan_to_num(seg_t, nan=np.inf), first)
    length = np.add.reduceat(seg_len[sel], first)
    ang = np.add.reduceat(seg_ang[sel], first)
    nseg = np.diff(np.r_[first, len(sel)])
    same_next = np.r_[prog.block[1:] == prog.block[:-1], False]
    spline = (prog.kind[sel[first]] == SPL) | (nseg > 1) | same_next[sel[first]]
    no_vel = ~np.isfinite(prog.vel_m_s[sel[first]])
    zero = (length == 0) & (ang == 0)
    reori = (length == 0) & (ang > 0)
    timed = ~zero & ~reori & ~no_vel
    short = timed & (t < cycle)
    out.update(cp_blocks=int(len(ub)), short_blocks=int(short.sum()),
               reorientation_blocks=int(reori.sum()), zero_blocks=int(zero.sum()),
               spline_blocks=int(spline.sum()))
    if timed.any():
        k = int(np.argmin(np.where(timed, t, np.inf)))
        fl, ln = at(int(sel[first[k]]))
        out["shortest_s"] = float(t[k])
        out["shortest_at"] = f"{fl}:{ln}"
    if no_vel.any():
        k = int(np.flatnonzero(no_vel)[0])
        fl, ln = at(int(sel[first[k]]))
        findings.append(KrlFinding("no_velocity", "a CP motion before any $VEL.CP: its speed "
                                   "is the controller's current one, not known to the check",
                                   fl, ln, "warning"))
    runs = _runs(short)
    for r, (lo, hi) in enumerate(runs):
        if r == max_listed:
            rest = sum(h - l for l, h in runs[r:])
            findings.append(KrlFinding("short_block", f"{rest} more blocks in "
                                       f"{len(runs) - r} more runs last less than one "
                                       f"interpolation cycle ({1000 * cycle:g} ms)",
                                       severity="warning"))
            break
        tmin = float(t[lo:hi].min())
        fl, ln = at(int(sel[first[lo]]))
        kind = "SPLINE block" if spline[lo] else KIND_NAMES[prog.kind[sel[first[lo]]]]
        v = float(prog.vel_m_s[sel[first[lo]]])
        many = hi - lo > 1
        findings.append(KrlFinding(
            "short_block", f"{hi - lo} {kind}{'s' if many else ''} from here "
            f"{'last' if many else 'lasts'} less than one interpolation cycle ({1000 * cycle:g} ms; the shortest "
            f"{1000 * tmin:.2f} ms at $VEL.CP = {v:g} m/s): the controller cannot hold the "
            "programmed speed", fl, ln, "warning"))
    return out


def _approximation(prog: KrlProgram, is_cp: np.ndarray, seg_len: np.ndarray,
                   findings: list, at) -> None:
    """C_DIS blends start at most half a block before the target (KUKA limits the
    approximation distance to half the block): where ``$APO.CDIS`` is more than that, the
    path blends over the whole of the short blocks and passes by their targets."""
    n = len(prog)
    if n < 2:
        return
    # C_DIS blends a LIN into the next LIN (SPLINE blocks are planned apart)
    nxt = np.r_[seg_len[1:], 0.0]
    nxt_lin = np.r_[prog.kind[1:] == LIN, False]
    half = 0.5 * np.minimum(seg_len, np.where(nxt_lin, nxt, np.inf))
    sel = (prog.kind == LIN) & (prog.approximation == _APPROX["C_DIS"]) & np.isfinite(prog.apo_cdis_mm) \
        & (prog.apo_cdis_mm > half) & (seg_len > 0)
    if sel.any():
        i = int(np.flatnonzero(sel)[0])
        fl, ln = at(i)
        findings.append(KrlFinding(
            "approximation", f"{int(sel.sum())} C_DIS targets with $APO.CDIS = "
            f"{float(prog.apo_cdis_mm[i]):g} mm have a neighbouring block shorter than "
            "2 x $APO.CDIS: the controller blends over them (limited to half a block) and "
            "does not pass through these points", fl, ln, "warning"))


def _load_check(robot, prog: KrlProgram, findings: list) -> None:
    """``$LOAD`` against the robot file's payload (mass and centre of mass)."""
    body = robot.description.payload
    if prog.load is None or prog.load.get("mass_kg") is None:
        if prog.load is not None:
            fl, _, ln = prog.load["where"].rpartition(":")
            findings.append(KrlFinding("load_unknown", f"$LOAD = {prog.load['text']}: the "
                                       "load data are the controller's, not checked",
                                       fl, int(ln), "warning"))
        return
    fl, _, ln = prog.load["where"].rpartition(":")
    m = float(prog.load["mass_kg"])
    cm = prog.load.get("cm_mm")
    bad = abs(m - body.mass_kg) > max(0.5, 0.02 * body.mass_kg)
    if cm is not None and not bad:
        bad = float(np.linalg.norm(np.asarray(cm) - np.asarray(body.com_mm))) > 5.0
    if bad:
        findings.append(KrlFinding(
            "load_mismatch", f"$LOAD has M {m:g} kg, CM {cm}; the robot file's payload has "
            f"{body.mass_kg:g} kg at {list(body.com_mm)} mm", fl, int(ln), "warning"))


def krl_path_arrays(check: KrlCheck) -> tuple[dict, dict]:
    """The commanded tool-tip path for ``robomill.artefacts.write_npz``: (arrays, payload).

    Per target, in its ``$BASE``: ``position_mm`` (n, 3), ``abc_deg`` (n, 3),
    ``base_R_tool`` (n, 3, 3), ``tool_axis`` (n, 3: the tool's -x, tip to spindle, as in
    the APT path), ``vel_m_s`` (programmed $VEL.CP), ``kind`` (:data:`KIND_NAMES`),
    ``approximation`` (:data:`APPROX_NAMES`), ``block``, ``frame``, ``file_index`` (into the
    payload's ``files``), ``line``, ``axes_deg``, ``status``, ``turn``, ``reachable``; per
    frame: ``world_T_base`` and ``flange_T_tool`` (NaN where unknown)."""
    p = check.program
    n = len(p)
    R = _transforms(np.nan_to_num(check.xyzabc))[:, :3, :3]
    R[~np.all(np.isfinite(check.xyzabc), axis=1)] = np.nan
    nan44 = np.full((4, 4), np.nan)
    arrays = {
        "position_mm": check.xyzabc[:, :3].copy(), "abc_deg": check.xyzabc[:, 3:].copy(),
        "base_R_tool": R, "tool_axis": -R[:, :, 0], "vel_m_s": p.vel_m_s.copy(),
        "kind": p.kind.astype(np.int8), "approximation": p.approximation.astype(np.int8),
        "block": p.block.copy(), "frame": p.frame.copy(), "file_index": p.file.copy(),
        "line": p.line.copy(), "axes_deg": check.axes_deg.copy(),
        "status": check.status.copy(), "turn": check.turn.copy(),
        "reachable": check.reachable.copy(),
        "world_T_base": np.array([f.base if f.base is not None else nan44
                                  for f in p.frames]).reshape(-1, 4, 4),
        "flange_T_tool": np.array([f.tool if f.tool is not None else nan44
                                   for f in p.frames]).reshape(-1, 4, 4),
    }
    payload = {"program": p.name, "files": list(p.files), "targets": n,
               "kind_names": list(KIND_NAMES), "approximation_names": list(APPROX_NAMES)}
    return arrays, payload


def check_summary(check: KrlCheck) -> dict:
    """Plain data of a check (for --json and the report)."""
    p = check.program
    from collections import Counter
    cats = Counter(nt.category for nt in p.notes)
    kinds = Counter(KIND_NAMES[k] for k in p.kind.tolist())
    return {
        "program": p.name, "files": list(p.files), "targets": len(p),
        "targets_by_kind": dict(sorted(kinds.items())), "samples_checked": check.samples,
        "reachable_targets": int(check.reachable.sum()),
        "first_target": {"xyzabc": [float(x) for x in check.xyzabc[0]] if len(p) else None,
                         "axes_deg": [float(x) for x in check.axes_deg[0]] if len(p) else None,
                         "status": int(check.status[0]) if len(p) else None,
                         "turn": int(check.turn[0]) if len(p) else None,
                         "at": p.where(0) if len(p) else None},
        "frames": [{"base": f.base_text, "base_at": f.base_where, "tool": f.tool_text,
                    "tool_at": f.tool_where, "known": f.base is not None and f.tool is not None,
                    "targets": int(np.count_nonzero(p.frame == k))}
                   for k, f in enumerate(p.frames)],
        "settings": p.settings, "load": p.load, "calls": list(p.calls), "io": list(p.io),
        "blocks": check.blocks, "speeds": check.speeds,
        "statements": {"unknown": cats.get("unknown", 0),
                       "not_modelled": cats.get("not_modelled", 0),
                       "control_flow": cats.get("control_flow", 0)},
        "notes": [nt.to_dict() for nt in p.notes],
        "findings": [f.to_dict() for f in check.findings],
        "errors": len(check.errors), "max_step_mm": check.max_step_mm,
    }
