"""From a compensated path (``compensation.npz``) to a KUKA KRL program: what ``robomill
emit-krl`` writes, as pure functions (the files are returned as bytes, never written here).

Frames (docs/krl.md):

- ``$BASE`` is the workpiece frame in the robot's base frame, ``world_T_workpiece``
  (robomill's ``world`` is the robot base, Table 1's frame 0; with the usual
  ``$ROBROOT`` = ``$WORLD`` that is also KUKA's WORLD), written as X, Y, Z, A, B, C.
- ``$TOOL`` is the TCP in KUKA's FLANGE frame, ``RobotModel.kuka_flange_T_tool()`` for the
  tool length of the job: its x is the tool's working direction (KUKA's tool convention).
- Every LIN target is the compensated TCP in base (= workpiece) coordinates: X, Y, Z the
  compensated tool tip, A, B, C the KUKA Z-Y'-X'' angles of ``workpiece_R_tool_comp``.

Motion lines: sample 0 is the target of the first ``PTP`` (with the status and turn of the
inverse kinematics there); every later sample is one ``LIN``, except inside a rapid move
whose samples the compensation left unchanged (no load there): such a move is written as
one ``LIN`` to its end. Rapids run at the config's ``rapid_vel_m_s``, feed moves at their
programmed feed (``$VEL.CP`` = feed / 60000 m/s).

Before anything is written, the program is read back from its bytes (``read_krl``) and
(1) its poses must equal the intended ones within the printed resolution, (2) every pose
as printed is checked again on the robot model (reachable, joint limits, singularities,
status, joint speeds at the speeds written into the program).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from robomill.compensate import (PathIK, SafetyLimits, check_path, exp_rotation,
    joint_speed_findings, log_rotation, sample_times_s, track_ik)
from robomill.errors import Finding, InputError
from robomill.robot import RobotModel
from robomill.rotations import abc_deg_from_matrix, matrix_from_abc_deg
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START

from .diff import matrices_from_abc_deg
from .reader import KrlRead, read_krl
from .writer import (DEG_DECIMALS, KrlConfig, KrlJob, LoadData, MM_DECIMALS, PtpPoint,
                     write_krl)

# half the last printed digit
MM_RESOLUTION = 0.5 * 10.0 ** -MM_DECIMALS
DEG_RESOLUTION = 0.5 * 10.0 ** -DEG_DECIMALS


def xyzabc_from_transform(a_T_b: np.ndarray) -> tuple[float, ...]:
    """KUKA frame X, Y, Z (mm), A, B, C (deg, Z-Y'-X'') of a 4x4 transform."""
    T = np.asarray(a_T_b, dtype=np.float64)
    a, b, c = abc_deg_from_matrix(T[:3, :3])
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), a, b, c)


def transform_from_xyzabc(f) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = matrix_from_abc_deg(f[3], f[4], f[5])
    T[:3, 3] = f[:3]
    return T


def abc_deg_batch(R: np.ndarray) -> np.ndarray:
    """KUKA A, B, C (deg) of many rotation matrices (n, 3, 3): the vectorised
    :func:`robomill.rotations.abc_from_matrix` (same formulas, same ranges: A, C in
    (-180, 180], B in [-90, 90]; at B = +-90 deg A = 0 and C carries the rotation)."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    err = np.abs(R @ np.transpose(R, (0, 2, 1)) - np.eye(3)).max(axis=(1, 2)) if len(R) \
        else np.zeros(0)
    if np.any(err > 1e-6) or np.any(np.linalg.det(R) < 0):
        i = int(np.argmax((err > 1e-6) | (np.linalg.det(R) < 0)))
        raise ValueError(f"orientation {i} is not a rotation matrix:\n{R[i]}")
    cb = np.hypot(R[:, 0, 0], R[:, 1, 0])
    b = np.arctan2(-R[:, 2, 0], cb)
    a = np.where(cb > 1e-12, np.arctan2(R[:, 1, 0], R[:, 0, 0]), 0.0)
    # the rest is RotX(C) = RotY(B)^T RotZ(A)^T R; C from its (2,1) and (1,1) entries
    ca, sa, cb_, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    # RotZ(A)^T R: rows 0, 1, 2
    r0 = ca[:, None] * R[:, 0] + sa[:, None] * R[:, 1]
    r1 = -sa[:, None] * R[:, 0] + ca[:, None] * R[:, 1]
    r2 = R[:, 2]
    # RotY(B)^T applied: row 1 stays r1, row 2 = sb * r0 + cb * r2
    m21 = sb * r0[:, 1] + cb_ * r2[:, 1]
    m11 = r1[:, 1]
    c = np.arctan2(m21, m11)
    a = np.where(a == -np.pi, np.pi, a)
    c = np.where(c == -np.pi, np.pi, c)
    return np.degrees(np.column_stack([a, b, c]))


def poses_xyzabc(p_mm: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(P, 6) X, Y, Z, A, B, C of positions (P, 3) and rotations (P, 3, 3)."""
    out = np.empty((len(p_mm), 6))
    out[:, :3] = p_mm
    out[:, 3:] = abc_deg_batch(R)
    return out


@dataclass(frozen=True)
class CompensatedProgram:
    """What emit-krl needs from ``compensation.npz`` (docs/artefacts.md)."""

    tcp_comp_mm: np.ndarray
    workpiece_R_tool_comp: np.ndarray
    tcp_ideal_mm: np.ndarray
    axes_rad: np.ndarray
    status: np.ndarray
    turn: np.ndarray
    kind: np.ndarray
    move: np.ndarray
    line: np.ndarray
    feed_mm_min: np.ndarray
    spindle_rpm: np.ndarray
    world_T_workpiece: np.ndarray
    kuka_flange_T_tool: np.ndarray
    spindle_dir: int = 1
    coolant: bool = True
    force_mean_N: np.ndarray | None = None      # (P, 3) simulated mean force, workpiece axes
    moment_mean_Nmm: np.ndarray | None = None   # (P, 3) mean moment about the TCP, workpiece axes
    deflection_mm: np.ndarray | None = None     # (P, 3) simulated deflection, workpiece axes

    def __len__(self) -> int:
        return len(self.tcp_comp_mm)


def program_from_arrays(arrays: dict, payload: dict, source: str) -> CompensatedProgram:
    """Validate a compensation artefact's arrays; InputError names the field."""
    need = {"tcp_comp_mm": 3, "workpiece_R_tool_comp": (3, 3), "tcp_ideal_mm": 3,
            "axes_deg": 6, "status": None, "turn": None, "kind": None, "move_index": None,
            "line": None, "feed_mm_min": None, "spindle_rpm": None}
    missing = [k for k in list(need) + ["world_T_workpiece", "kuka_flange_T_tool"]
               if k not in arrays]
    if missing:
        raise InputError(f"missing arrays {missing}", file=source)
    P = len(arrays["tcp_comp_mm"])
    if P < 2:
        raise InputError(f"{P} poses; a program needs at least 2", file=source)
    for k, tail in need.items():
        shp = (P,) if tail is None else (P, tail) if isinstance(tail, int) else (P,) + tail
        if np.shape(arrays[k]) != shp:
            raise InputError(f"array {k} has shape {np.shape(arrays[k])}", file=source,
                             expected=str(shp))
    for k in ("world_T_workpiece", "kuka_flange_T_tool"):
        if np.shape(arrays[k]) != (4, 4):
            raise InputError(f"array {k} has shape {np.shape(arrays[k])}", file=source,
                             expected="(4, 4)")
    for k in ("tcp_comp_mm", "workpiece_R_tool_comp", "axes_deg", "world_T_workpiece",
              "kuka_flange_T_tool"):
        if not np.all(np.isfinite(arrays[k])):
            raise InputError(f"array {k} is not finite", file=source)
    kind = np.asarray(arrays["kind"])
    line = np.asarray(arrays["line"])
    feed = np.asarray(arrays["feed_mm_min"], dtype=np.float64)
    rpm = np.asarray(arrays["spindle_rpm"], dtype=np.float64)

    def bad(mask: np.ndarray, what: str, expected: str) -> None:
        if np.any(mask):
            i = int(np.flatnonzero(mask)[0])
            raise InputError(f"{what} at sample {i} (APT line {int(line[i])})", file=source,
                             text=repr(float(np.asarray(arrays[what.split()[0]])[i])),
                             expected=expected)

    bad(~np.isin(kind, (KIND_START, KIND_RAPID, KIND_FEED)), "kind of move",
        f"{KIND_START} (start), {KIND_RAPID} (rapid) or {KIND_FEED} (feed)")
    bad((kind == KIND_FEED) & ~(np.isfinite(feed) & (feed > 0)), "feed_mm_min of a feed move",
        "a finite feed > 0 mm/min")
    bad(~(np.isfinite(rpm) & (rpm >= 0)), "spindle_rpm", "a finite speed >= 0 1/min")
    forces = {}
    for k in ("force_mean_N", "moment_mean_Nmm", "deflection_mm"):
        if k in arrays:
            a = np.asarray(arrays[k], dtype=np.float64)
            if a.shape != (P, 3) or not np.all(np.isfinite(a)):
                raise InputError(f"array {k} has shape {a.shape} or is not finite",
                                 file=source, expected=f"({P}, 3), finite")
            forces[k] = a
    sd = payload.get("spindle_dir", 1)
    return CompensatedProgram(
        tcp_comp_mm=np.asarray(arrays["tcp_comp_mm"], dtype=np.float64),
        workpiece_R_tool_comp=np.asarray(arrays["workpiece_R_tool_comp"], dtype=np.float64),
        tcp_ideal_mm=np.asarray(arrays["tcp_ideal_mm"], dtype=np.float64),
        axes_rad=np.radians(np.asarray(arrays["axes_deg"], dtype=np.float64)),
        status=np.asarray(arrays["status"], dtype=np.int64),
        turn=np.asarray(arrays["turn"], dtype=np.int64),
        kind=np.asarray(arrays["kind"]).astype(np.int8),
        move=np.asarray(arrays["move_index"], dtype=np.int64),
        line=np.asarray(arrays["line"], dtype=np.int64),
        feed_mm_min=np.asarray(arrays["feed_mm_min"], dtype=np.float64),
        spindle_rpm=np.asarray(arrays["spindle_rpm"], dtype=np.float64),
        world_T_workpiece=np.asarray(arrays["world_T_workpiece"], dtype=np.float64),
        kuka_flange_T_tool=np.asarray(arrays["kuka_flange_T_tool"], dtype=np.float64),
        spindle_dir=-1 if sd == -1 else 1, coolant=bool(payload.get("coolant", True)),
        **forces)


def motion_samples(prog: CompensatedProgram, collapse_rapids: bool = True) -> np.ndarray:
    """Indices of the samples that become motion targets: 0 (the PTP), then every sample
    but the inner ones of rapid moves the compensation did not change (module doc)."""
    P = len(prog)
    keep = np.ones(P, dtype=bool)
    if collapse_rapids:
        last_of_move = np.r_[prog.move[1:] != prog.move[:-1], True]
        moved = np.linalg.norm(prog.tcp_comp_mm - prog.tcp_ideal_mm, axis=1) > 1e-9
        # a rapid's inner samples go only if no sample of the move was changed (moves are
        # contiguous runs of samples)
        starts = np.flatnonzero(np.r_[True, prog.move[1:] != prog.move[:-1]])
        run_moved = np.add.reduceat(moved.astype(np.int64), starts) > 0
        run_id = np.cumsum(np.r_[True, prog.move[1:] != prog.move[:-1]]) - 1
        inner_rapid = (prog.kind == KIND_RAPID) & ~last_of_move & ~run_moved[run_id]
        keep &= ~inner_rapid
    keep[0] = True
    return np.flatnonzero(keep)


THIN_CHORD_MM = 0.002
"""LIN mode: a target is left out where the straight line between its neighbours passes
within this distance of it (two units of the printed resolution: the program cannot state
the compensated path better than that)."""
THIN_ORI_DEG = 0.002
"""... and where the orientation interpolated between them is within this angle of its own
(at the paper's tool, 0.002 deg tilts a point 20 mm up the flutes by 0.7 um)."""
THIN_MAX_SKIP = 64


def thin_targets(prog: CompensatedProgram, idx: np.ndarray, vel_m_s: np.ndarray,
                 chord_mm: float = THIN_CHORD_MM, ori_deg: float = THIN_ORI_DEG,
                 max_skip: int = THIN_MAX_SKIP) -> np.ndarray:
    """The motion targets ``idx`` less those that a straight LIN between their neighbours
    reproduces within ``chord_mm`` (position) and ``ori_deg`` (the orientation interpolated
    along the line as a rotation, as KUKA's ``$ORI_TYPE = #VAR`` does). Greedy from each kept
    target: the next kept one is the farthest (at most ``max_skip`` on) for which every
    target in between is within both tolerances. Targets where the speed or the spindle
    changes, and the last one of every move, are always kept."""
    n = len(idx)
    if n <= 2:
        return idx
    p = prog.tcp_comp_mm[idx]
    R = prog.workpiece_R_tool_comp[idx]
    rpm = prog.spindle_rpm[idx]
    move = prog.move[idx]
    fixed = np.zeros(n, bool)
    fixed[0] = fixed[-1] = True
    fixed[1:] |= (vel_m_s[1:] != vel_m_s[:-1]) | (rpm[1:] != rpm[:-1])
    fixed[:-1] |= (vel_m_s[1:] != vel_m_s[:-1]) | (move[1:] != move[:-1])
    tol_rad = np.radians(ori_deg)
    keep = [0]
    a = 0
    while a < n - 1:
        b = a + 1
        while b + 1 < n and b + 1 - a <= max_skip and not fixed[b]:
            c = b + 1
            seg = p[c] - p[a]
            L2 = float(seg @ seg)
            mid = p[a + 1:c]
            s = np.clip((mid - p[a]) @ seg / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(mid))
            d = np.linalg.norm(mid - (p[a] + s[:, None] * seg), axis=1)
            if d.max() > chord_mm:
                break
            w = log_rotation(R[a].T @ R[c])[0]
            Rs = R[a] @ exp_rotation(s[:, None] * w[None, :])
            err = np.linalg.norm(log_rotation(np.transpose(Rs, (0, 2, 1)) @ R[a + 1:c]), axis=1)
            if err.max() > tol_rad:
                break
            b = c
        keep.append(b)
        a = b
    return idx[np.asarray(keep)]


MIRROR_ABS_MM = 0.01
MIRROR_REL = 0.1
"""The commanded pose mirrors the simulated deflection d (eq. 11) plus the iterations'
correction for the compliance at the commanded pose: |(ideal - commanded) - d| may be at most
MIRROR_REL |d| + MIRROR_ABS_MM (on the samples and a real job it is under 3e-4 mm)."""
MAX_DEFLECTION_MM = 5.0
"""A deflection (static, or simulated with its dynamics) beyond this is refused as impossible for milling (5 mm on a KR 240,
whose TCP compliance is 0.2-1 um/N, takes 5-25 kN; the paper's slot cut makes 650 N)."""


def compensation_bound_findings(robot: RobotModel, prog: CompensatedProgram
                                ) -> list[Finding]:
    """Refuse a compensation that the simulation cannot have made: at every sample the
    commanded pose must mirror the simulated deflection d (|ideal - commanded - d| <=
    MIRROR_REL |d| + MIRROR_ABS_MM), and neither d nor the static C(q) w of the simulated
    mean wrench may exceed MAX_DEFLECTION_MM (errors, one per kind with the first APT line
    and the count). d is not bounded by C(q) w: with chatter (a real facing job at 1.3 b_cr)
    the simulated mean deflection reaches 73 times it where the mean force is small. Without
    d in the artefact the mirror is checked against C(q) w."""
    offset = prog.tcp_ideal_mm - prog.tcp_comp_mm
    P = len(prog)
    if prog.force_mean_N is None:
        static = np.zeros((P, 3))
    else:
        wR = prog.world_T_workpiece[:3, :3]
        M = prog.moment_mean_Nmm if prog.moment_mean_Nmm is not None else np.zeros((P, 3))
        wrench = np.concatenate([prog.force_mean_N @ wR.T, M @ wR.T], axis=1)
        static = robot.deflection_batch(robot.q_from_axes(prog.axes_rad), wrench)[:, :3] @ wR
    d = prog.deflection_mm if prog.deflection_mm is not None else static
    snorm = np.linalg.norm(static, axis=1)
    dnorm = np.linalg.norm(d, axis=1)
    miss = np.linalg.norm(offset - d, axis=1)
    out = []

    def report(mask: np.ndarray, kind: str, text: str) -> None:
        if np.any(mask):
            i = int(np.flatnonzero(mask)[0])
            out.append(Finding(kind, f"{text.format(i=i)} ({int(mask.sum())} samples); the "
                               "compensation is not what the simulation can have made: "
                               "no KRL written", int(prog.line[i])))

    report(snorm > MAX_DEFLECTION_MM, "compensation_bound",
           f"the simulated forces deflect the robot by more than {MAX_DEFLECTION_MM:g} mm")
    bad = miss > MIRROR_REL * dnorm + MIRROR_ABS_MM
    report(bad, "compensation_bound", "the commanded pose of sample {i} is "
           + (f"{miss[bad][0]:.3f} mm from the mirrored deflection" if bad.any() else ""))
    report(dnorm > MAX_DEFLECTION_MM, "compensation_bound",
           f"the simulated deflection exceeds {MAX_DEFLECTION_MM:g} mm")
    return out


CUTTING_FORCE_N = 5.0
"""A sample whose simulated mean force exceeds this is cutting (validation's cut_runs)."""


def spindle_findings(prog: CompensatedProgram, cfg: KrlConfig) -> list[Finding]:
    """A spindle speed above the spindle's maximum (the analog output would leave -1..1),
    and cutting with the spindle off: samples where the simulation's forces say the tool is
    in the material but the spindle is at 0."""
    out = []
    over = prog.spindle_rpm > cfg.spindle_max_rpm
    if np.any(over):
        i = int(np.flatnonzero(over)[0])
        out.append(Finding("spindle_speed", (
            f"spindle speed {prog.spindle_rpm[i]:g} 1/min above the spindle's maximum "
            f"{cfg.spindle_max_rpm:g} 1/min (spindle_max_rpm of the cell KRL config) at "
            f"{int(over.sum())} samples"), int(prog.line[i])))
    if prog.force_mean_N is not None:
        cutting = np.linalg.norm(prog.force_mean_N, axis=1) > CUTTING_FORCE_N
        off = cutting & (prog.spindle_rpm <= 0)
        if np.any(off):
            i = int(np.flatnonzero(off)[0])
            out.append(Finding("spindle_off", (
                f"the tool cuts with the spindle off ({int(off.sum())} samples with a "
                f"simulated force over {CUTTING_FORCE_N:g} N at spindle speed 0)"),
                int(prog.line[i])))
    return out


def short_block_findings(poses: np.ndarray, start_pose, vel_m_s: np.ndarray, lines: np.ndarray,
                         ipo_cycle_s: float) -> list[Finding]:
    """LIN mode: the motion blocks that last less than one interpolation cycle at their
    programmed speed (the controller cannot plan them as programmed; warnings, one per APT
    line with the count)."""
    pts = np.vstack([np.asarray(start_pose, float)[None, :3], poses[:, :3]])
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dur = length / (1000.0 * np.maximum(vel_m_s, 1e-12))
    short = np.flatnonzero(dur < ipo_cycle_s)
    out = []
    for ln in sorted(set(int(x) for x in lines[short])):
        k = short[lines[short] == ln]
        out.append(Finding("short_block", (
            f"{len(k)} LIN block(s) shorter than one interpolation cycle ({ipo_cycle_s * 1e3:g} "
            f"ms) at their speed, the shortest {dur[k].min() * 1e3:.1f} ms "
            f"({length[k[np.argmin(dur[k])]]:.3f} mm); --motion spline passes through them"),
            ln, severity="warning"))
    return out


def path_speed_m_s(prog: CompensatedProgram, idx: np.ndarray, cfg: KrlConfig) -> np.ndarray:
    feed = prog.feed_mm_min[idx]
    v = np.where((prog.kind[idx] == KIND_FEED) & np.isfinite(feed) & (feed > 0),
                 feed / 60000.0, cfg.rapid_vel_m_s)
    return v


def tool_load(robot: RobotModel) -> LoadData | None:
    """``$LOAD`` of the robot file's payload (spindle and tool): its mass, its centre of mass
    in KUKA's FLANGE frame (= frame 8, whose axes the payload's box has) and the principal
    moments of inertia of the uniform box about it. None without a payload."""
    body = robot.description.payload
    if not body.mass_kg > 0:
        return None
    J = np.diag(body.inertia_kg_mm2()) * 1e-6  # kg*mm^2 -> kg*m^2
    return LoadData(float(body.mass_kg), (*map(float, body.com_mm), 0.0, 0.0, 0.0),
                    (float(J[0]), float(J[1]), float(J[2])))


def build_job(prog: CompensatedProgram, name: str, cfg: KrlConfig,
              comments: tuple[str, ...] = (), collapse_rapids: bool = True,
              load: LoadData | None = None) -> tuple[KrlJob, np.ndarray]:
    """The :class:`KrlJob` of a compensated program and the sample index of each motion
    target (index 0: the PTP start; the rest: the LIN targets in order)."""
    idx = motion_samples(prog, collapse_rapids)
    if cfg.motion == "lin":
        idx = thin_targets(prog, idx, path_speed_m_s(prog, idx, cfg))
    poses = poses_xyzabc(prog.tcp_comp_mm[idx], prog.workpiece_R_tool_comp[idx])
    vel = path_speed_m_s(prog, idx, cfg)
    i0 = int(idx[0])
    job = KrlJob(
        name=name, base_frame=xyzabc_from_transform(prog.world_T_workpiece),
        tool_frame=xyzabc_from_transform(prog.kuka_flange_T_tool),
        start_pose=tuple(float(x) for x in poses[0]), status=int(prog.status[i0]),
        turn=int(prog.turn[i0]), start_axes_deg=tuple(float(x) for x in
                                                       np.degrees(prog.axes_rad[i0])),
        poses=poses[1:], vel_m_s=vel[1:], spindle_rpm=prog.spindle_rpm[idx[1:]],
        spindle_dir=prog.spindle_dir, coolant=prog.coolant, comments=comments, load=load)
    return job, idx


def read_back(files: dict[str, bytes], name: str) -> KrlRead:
    return read_krl({k: v.decode("ascii") for k, v in files.items()}, name)


def readback_errors(back: KrlRead, job: KrlJob) -> list[str]:
    """Differences between the program as read back and the job beyond the printed
    resolution (positions per coordinate; orientations as rotations, whose error from
    rounding three angles is at most the sum of the three roundings)."""
    out = []
    if len(back.poses) != len(job.poses):
        return [f"{len(back.poses)} motion lines read back, {len(job.poses)} planned"]
    want = np.vstack([np.asarray(job.start_pose)[None], job.poses])
    got = np.vstack([np.asarray(back.start_pose)[None], back.poses])
    dm = np.abs(got[:, :3] - want[:, :3]).max(axis=1) if len(got) else np.zeros(0)
    bad = np.flatnonzero(dm > MM_RESOLUTION + 1e-9)
    if len(bad):
        out.append(f"motion line {bad[0]}: position differs by {dm[bad[0]]:.6f} mm")
    Rw = matrices_from_abc_deg(want[:, 3:])
    Rg = matrices_from_abc_deg(got[:, 3:])
    ang = np.degrees(np.linalg.norm(log_rotation(Rg @ np.transpose(Rw, (0, 2, 1))), axis=1))
    bad = np.flatnonzero(ang > 3 * DEG_RESOLUTION + 1e-9)
    if len(bad):
        out.append(f"motion line {bad[0]}: orientation differs by {ang[bad[0]]:.6f} deg")
    if (back.status, back.turn) != (job.status, job.turn):
        out.append("status/turn differ")
    return out


def check_program(robot: RobotModel, prog: CompensatedProgram, back: KrlRead,
                  job: KrlJob, idx: np.ndarray, cfg: KrlConfig,
                  limits: SafetyLimits = SafetyLimits()) -> list[Finding]:
    """The safety check of the program as printed and read back (module doc, point 2)."""
    printed = np.vstack([np.asarray(back.start_pose)[None], back.poses])
    W = prog.world_T_workpiece
    R_wp = matrices_from_abc_deg(printed[:, 3:])
    T = np.empty((len(printed), 4, 4))
    T[:, :3, :3] = W[:3, :3][None] @ R_wp
    T[:, :3, 3] = printed[:, :3] @ W[:3, :3].T + W[:3, 3]
    T[:, 3] = [0.0, 0.0, 0.0, 1.0]
    ik: PathIK = track_ik(robot, T, prog.axes_rad[idx])
    vel_mm_s = 1000.0 * np.r_[job.vel_m_s[0] if len(job.vel_m_s) else 1.0, job.vel_m_s]
    findings, m = check_path(robot, ik, prog.line[idx], vel_mm_s, printed[:, :3], limits,
                             sample_index=idx)
    if ik.reachable[0] and (int(m.status[0]), int(m.turn[0])) != (job.status, job.turn):
        findings.append(Finding("start_configuration", (
            f"the printed start pose has status {int(m.status[0])} and turn "
            f"{int(m.turn[0])}, the program says S {job.status}, T {job.turn}"),
            int(prog.line[idx[0]])))
    # joint speeds over every sample of the compensation at the speeds written
    all_idx = np.arange(len(prog))
    v_all = 1000.0 * path_speed_m_s(prog, all_idx, cfg)
    dt = sample_times_s(prog.tcp_comp_mm, v_all)
    names = tuple(a.name for a in robot.description.axes)
    have = {(f.kind, f.line) for f in findings}
    for f in joint_speed_findings(prog.axes_rad, dt, robot.description.axes_max_speed_rad_s,
                                  prog.line, names, limits.speed_fraction):
        if (f.kind, f.line) not in have:
            findings.append(f)
    findings.sort(key=lambda f: (f.line if f.line is not None else -1, f.kind, f.message))
    return findings


APPROACH_TRIES = 4
"""approach_mm, then half, a quarter and an eighth of it: the first the robot reaches."""


def approach_points(robot: RobotModel, prog: CompensatedProgram, idx: np.ndarray,
                    cfg: KrlConfig, limits: SafetyLimits = SafetyLimits()
                    ) -> tuple[PtpPoint | None, PtpPoint | None, list[Finding]]:
    """The PTP targets before the first and after the last motion target: each pose moved
    back along the tool axis (-x of the TCP frame, away from the part) by ``approach_mm``,
    or half, a quarter, an eighth of it where the robot cannot reach that (inside the joint
    limits' margin, in the pose's own configuration: axes tracked from its own, status and
    turn of those axes), the orientation kept; none with ``approach_mm = 0``. Where no
    distance is reachable there is none, with a warning (the PTPs' collision check then
    decides)."""
    if cfg.approach_mm <= 0:
        return None, None, []
    from robomill.robot import status_turn

    W = np.asarray(prog.world_T_workpiece, dtype=np.float64)
    margin = np.radians(limits.joint_margin_deg)
    out: list[PtpPoint | None] = []
    findings = []
    for i, what in ((int(idx[0]), "approach above the start pose"),
                    (int(idx[-1]), "retract from the last pose")):
        R = prog.workpiece_R_tool_comp[i]
        found = None
        for k in range(APPROACH_TRIES):
            d = cfg.approach_mm / 2 ** k
            p = prog.tcp_comp_mm[i] - d * R[:, 0]
            T = np.eye(4)
            T[:3, :3] = W[:3, :3] @ R
            T[:3, 3] = W[:3, :3] @ p + W[:3, 3]
            ik = track_ik(robot, T[None], prog.axes_rad[i][None])
            ax = ik.axes_rad[0]
            if ik.reachable[0] and np.all((ax >= robot.axes_min_rad + margin)
                                          & (ax <= robot.axes_max_rad - margin)):
                s_, t_ = status_turn(robot, ax)
                found = PtpPoint(tuple(float(x) for x in poses_xyzabc(p[None], R[None])[0]),
                                 int(s_), int(t_), tuple(float(x) for x in np.degrees(ax)),
                                 float(d))
                break
        if found is None:
            findings.append(Finding("approach", (
                f"no {what}: {cfg.approach_mm:g} mm back along the tool axis, nor an eighth "
                f"of it, is inside the joint limits' {limits.joint_margin_deg:g} deg margin"),
                int(prog.line[i]), severity="warning"))
        out.append(found)
    return out[0], out[1], findings


def ptp_motions(job: KrlJob, prog: CompensatedProgram, cfg: KrlConfig
                ) -> list[tuple[str, np.ndarray, np.ndarray, int]]:
    """The program's PTP motions as (name, axes from, axes to (rad), APT line): from HOME
    (``cfg.home_axes_deg``) to the approach and the start pose, and from the last pose to
    the retract and back to HOME, as the program has them."""
    home = (None if cfg.home_axes_deg is None
            else np.radians(np.asarray(cfg.home_axes_deg, dtype=np.float64)))
    start = np.radians(np.asarray(job.start_axes_deg, dtype=np.float64))
    last = np.asarray(prog.axes_rad[-1], dtype=np.float64)
    app = None if job.approach is None else np.radians(np.asarray(job.approach.axes_deg))
    ret = None if job.retract is None else np.radians(np.asarray(job.retract.axes_deg))
    l0, l1 = int(prog.line[0]), int(prog.line[-1])
    out = []
    if home is not None:
        out.append(("from HOME to the approach" if app is not None else
                    "from HOME to the start pose", home, app if app is not None else start, l0))
    if app is not None:
        out.append(("from the approach to the start pose", app, start, l0))
    if ret is not None:
        out.append(("from the last pose to the retract", last, ret, l1))
    if home is not None:
        out.append(("from the retract back to HOME" if ret is not None else
                    "from the last pose back to HOME", ret if ret is not None else last,
                    home, l1))
    return out


def emit_program(robot: RobotModel, prog: CompensatedProgram, name: str,
                 cfg: KrlConfig = KrlConfig(), *, comments: tuple[str, ...] = (),
                 limits: SafetyLimits = SafetyLimits(), collapse_rapids: bool = True
                 ) -> tuple[dict[str, bytes], KrlJob, list[Finding]]:
    """The program's files, its job and the findings of the check of the printed program
    (with a compensation beyond what its forces can produce and a spindle speed above the
    spindle's maximum as errors). The caller writes the files only when no finding is an
    error."""
    unsafe = compensation_bound_findings(robot, prog) + spindle_findings(prog, cfg)
    job, idx = build_job(prog, name, cfg, comments, collapse_rapids, tool_load(robot))
    approach, retract, far = approach_points(robot, prog, idx, cfg, limits)
    unsafe += far
    job = replace(job, approach=approach, retract=retract)
    files = write_krl(job, cfg)
    back = read_back(files, name)
    problems = readback_errors(back, job)
    if problems:  # the writer and the reader disagree: a bug, not bad input
        raise RuntimeError("the KRL read back differs from what was planned: "
                           + "; ".join(problems))
    findings = unsafe + check_program(robot, prog, back, job, idx, cfg, limits)
    if cfg.home_axes_deg is not None:
        home = np.radians(np.asarray(cfg.home_axes_deg, dtype=np.float64))
        out = np.flatnonzero((home < robot.axes_min_rad) | (home > robot.axes_max_rad))
        if len(out):
            findings.append(Finding("home_position", (
                f"the cell's home position {list(cfg.home_axes_deg)} deg is outside the joint "
                f"limits of A{int(out[0]) + 1}"), None))
    if cfg.motion == "lin":
        findings += short_block_findings(job.poses, job.start_pose, job.vel_m_s,
                                         prog.line[idx[1:]], cfg.ipo_cycle_s)
    findings.sort(key=lambda f: (f.line if f.line is not None else -1, f.kind, f.message))
    return files, job, findings


__all__ = ["abc_deg_batch", "CompensatedProgram", "program_from_arrays", "build_job", "tool_load",
           "thin_targets", "short_block_findings", "compensation_bound_findings",
           "spindle_findings",
           "emit_program", "approach_points", "ptp_motions",
           "check_program", "readback_errors", "read_back", "motion_samples", "poses_xyzabc",
           "xyzabc_from_transform", "transform_from_xyzabc", "MM_RESOLUTION",
           "DEG_RESOLUTION"]
