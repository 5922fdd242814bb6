"""Process design (the paper's section 7): stability lobes along the feed directions the
toolpath uses, radial immersion by feed direction, spindle speed and axial depth.

Conventions: the lobes are computed in Altintas's frame of each cut (robomill/cutting/lobes.py):
x_A = the feed direction (made orthogonal to the tool axis), y_A = z_tool × x_A, with
z_tool the tool axis from the tip to the spindle. A TCP FRF H (3×3, world axes, mm/N) is
projected onto that plane: H_A = Eᵀ H E, E = [x_A y_A] (3×2).

Cutting coefficients for the lobes come from the material's eq. 10 coefficients (MODEL.md's
signs): the tangential coefficient K_t = -k_nc (N/mm²) and the radial K_r = k_dc / k_nc
(the ratio of -k_dc to -k_nc). For EN AW-2007: K_t = 672 N/mm², K_r = 0.114.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robomill.cutting import (CuttingCoefficients, Lobes, directional_lobes, frf_grid,
    immersion_angles, stability_lobes, tool_directional_factor)


def lobe_coefficients(c: CuttingCoefficients) -> tuple[float, float]:
    """(K_t N/mm², K_r ratio) of the zero-order lobes from eq. 10's coefficients."""
    kt = -c.k_nc
    if not kt > 0:
        raise ValueError(f"k_nc = {c.k_nc} N/mm² must be negative (force opposing the cut)")
    return kt, c.k_dc / c.k_nc


def cut_frame(feed_dir: np.ndarray, tool_axis: np.ndarray) -> np.ndarray:
    """E = [x_A y_A] (3×2): the feed direction made orthogonal to the tool axis, and
    z_tool × x_A."""
    z = np.asarray(tool_axis, dtype=np.float64)
    z = z / np.linalg.norm(z)
    f = np.asarray(feed_dir, dtype=np.float64)
    x = f - (f @ z) * z
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise ValueError("the feed direction is parallel to the tool axis (a plunge has no "
                         "lateral lobes)")
    x = x / nx
    return np.column_stack([x, np.cross(z, x)])


def project_frf(H: np.ndarray, E: np.ndarray) -> np.ndarray:
    """H_A (F, 2, 2) = Eᵀ H E for H (F, 3, 3) (and (F, 3, 3) for E (3, 3))."""
    H = np.asarray(H)
    E = np.asarray(E)
    if (H.dtype != np.complex128 or E.dtype != np.float64 or H.ndim != 3 or E.ndim != 2
            or H.shape[1:] != (E.shape[0], E.shape[0])):
        return np.einsum("ai,fab,bj->fij", E, H, E)
    from ._kernels import congruence
    out = np.empty((H.shape[0], E.shape[1], E.shape[1]), dtype=np.complex128)
    # np.einsum("ai,fab,bj->fij", E, H, E) bit for bit, ~5x faster
    congruence(np.ascontiguousarray(E), np.ascontiguousarray(H), out)
    return out


def planar_frf(H2_xy: np.ndarray, feed_angle_rad: float) -> np.ndarray:
    """A measured 2×2 FRF in the x, y axes of its measurement (tool axis along +z) turned
    into the cut frame of a feed at ``feed_angle_rad`` from +x."""
    c, s = math.cos(feed_angle_rad), math.sin(feed_angle_rad)
    E = np.array([[c, -s], [s, c]])
    return np.einsum("ai,fab,bj->fij", E, np.asarray(H2_xy), E)


@dataclass(frozen=True)
class Occupancy:
    """Path length of the feed moves per direction bin (world XY angle of the motion,
    degrees in [0, 360)); plunges (motion mostly along the tool axis) are counted apart."""

    bin_deg: float
    centers_deg: np.ndarray
    length_mm: np.ndarray
    plunge_mm: float

    def occupied(self, min_fraction: float = 0.0) -> np.ndarray:
        total = float(self.length_mm.sum())
        return np.flatnonzero(self.length_mm > max(min_fraction * total, 0.0))

    def to_dict(self) -> dict:
        return {"bin_deg": self.bin_deg, "centers_deg": self.centers_deg,
                "length_mm": self.length_mm, "plunge_mm": self.plunge_mm}


def feed_direction(delta_world: np.ndarray, axis_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit feed directions orthogonal to the tool axis, and whether each move is lateral
    (its component across the axis is at least half its length)."""
    d = np.asarray(delta_world, dtype=np.float64)
    a = np.asarray(axis_world, dtype=np.float64)
    lat = d - np.sum(d * a, axis=1, keepdims=True) * a
    L = np.linalg.norm(d, axis=1)
    nl = np.linalg.norm(lat, axis=1)
    lateral = (L > 0) & (nl >= 0.5 * L)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(nl[:, None] > 0, lat / nl[:, None], 0.0)
    return u, lateral


def occupancy_map(position_mm: np.ndarray, axis: np.ndarray, feed: np.ndarray,
                  world_R_workpiece: np.ndarray, bin_deg: float = 10.0) -> Occupancy:
    """Occupancy of consecutive samples (P, 3) in the workpiece frame: the piece from
    sample i-1 to i counts when ``feed[i]`` (a feed move, not a rapid)."""
    if not (0 < bin_deg <= 180 and (360.0 / bin_deg).is_integer()):
        raise ValueError(f"bin of {bin_deg} deg must divide 360")
    R = np.asarray(world_R_workpiece, dtype=np.float64)
    p = np.asarray(position_mm) @ R.T
    a = np.asarray(axis) @ R.T
    d = np.diff(p, axis=0)
    L = np.linalg.norm(d, axis=1)
    u, lateral = feed_direction(d, a[1:])
    use = np.asarray(feed)[1:].astype(bool) & (L > 0)
    ang = np.degrees(np.arctan2(u[:, 1], u[:, 0])) % 360.0
    n_bins = int(round(360.0 / bin_deg))
    idx = np.floor((ang + 0.5 * bin_deg) / bin_deg).astype(int) % n_bins
    length = np.bincount(idx[use & lateral], weights=L[use & lateral], minlength=n_bins)
    centers = np.arange(n_bins) * bin_deg
    return Occupancy(float(bin_deg), centers, length, float(L[use & ~lateral].sum()))


@dataclass(frozen=True)
class SpeedChoice:
    rpm: float
    a_lim_mm: float           # the smallest critical depth over the cases at that speed
    a_lim_by_case: np.ndarray


def choose_speed(lobes: list[Lobes], rpm_min: float, rpm_max: float,
                 prefer_high: bool = True) -> SpeedChoice:
    """The spindle speed in [rpm_min, rpm_max] whose smallest critical depth over all the
    cases (directions, poses) is largest: the most stable pocket common to all of them.
    Ties (within 0.1 %) go to the higher speed (more material removal at constant f_z)."""
    if not lobes:
        raise ValueError("no lobe diagrams to choose a speed from")
    rpm = lobes[0].rpm
    for lb in lobes[1:]:
        if lb.rpm.shape != rpm.shape or not np.allclose(lb.rpm, rpm):
            raise ValueError("lobe diagrams on different speed grids")
    inside = (rpm >= rpm_min) & (rpm <= rpm_max)
    if not inside.any():
        raise ValueError(f"no lobe speeds inside the spindle's range {rpm_min}..{rpm_max} 1/min")
    env = np.min(np.stack([lb.a_lim_mm for lb in lobes]), axis=0)
    env_in = np.where(inside, env, -np.inf)
    best = float(np.max(env_in))
    tol = 1e-3 * best if math.isfinite(best) else 0.0
    cand = np.flatnonzero(env_in >= best - tol)
    i = int(cand[-1] if prefer_high else cand[0])
    return SpeedChoice(float(rpm[i]), float(env[i]),
                       np.array([lb.a_lim_mm[i] for lb in lobes]))


def _lobe_speeds(lo: float, hi: float, options) -> tuple[float, float]:
    """The speed grid of the lobes: the chosen range, or for one fixed speed (lo == hi) a
    band of ``options.speed_band`` above it (below it at the spindle's maximum), the fixed
    speed an end of the grid, so the lobes there are on the grid exactly and the plot shows
    what the neighbouring speeds would give."""
    if lo < hi:
        return lo, hi
    if lo < options.spindle_max_rpm:
        return lo, min(lo * (1 + options.speed_band), options.spindle_max_rpm)
    return max(lo * (1 - options.speed_band), options.spindle_min_rpm), lo


def cut_frame3(feed_dir: np.ndarray, tool_axis: np.ndarray) -> np.ndarray:
    """E3 = [x_A y_A z_tool] (3×3): :func:`cut_frame` and the unit tool axis."""
    z = np.asarray(tool_axis, dtype=np.float64)
    return np.column_stack([cut_frame(feed_dir, z), z / np.linalg.norm(z)])


def case_lobes(H3: np.ndarray, freq_hz: np.ndarray, feed_dir: np.ndarray, tool_axis: np.ndarray,
               coefficients: CuttingCoefficients, n_flutes: int, ae_mm: float,
               diameter_mm: float, down: bool, rpm_min: float, rpm_max: float,
               n_rpm: int = 2000, helix_deg: float = 45.0, hand: int = 1) -> Lobes:
    """3-D lobes of one cut: a feed direction at a pose (its TCP FRF H3, world axes), the
    directional factor linearised from the flute-segment model with the axial row
    (:func:`robomill.cutting.lobes.tool_directional_factor`)."""
    st, ex = immersion_angles(min(ae_mm, diameter_mm), diameter_mm, down)
    B = tool_directional_factor(coefficients, diameter_mm, n_flutes, helix_deg, st, ex,
                                hand=hand)
    return directional_lobes(freq_hz, project_frf(H3, cut_frame3(feed_dir, tool_axis)), B,
                             n_flutes, rpm_min=rpm_min, rpm_max=rpm_max, n_rpm=n_rpm)


def straight_cut_map(shape, ae_mm: float, ap_mm: float, down: bool, *, n_angle: int = 360,
                     ds_mm: float = 0.1) -> np.ndarray:
    """The engagement map (robomill/stock/engagement.py's convention) of a straight cut fed along
    the tool frame's +x: material where the envelope's profile point at height
    0 < z <= a_p lies in the front half (x > 0) and, for a side cut, within a_e of the wall
    side: right of the feed (y < 0) for down milling with M03, left (y > 0) for up
    milling. a_e >= D is a full slot. The flat bottom sees no material (the floor is at
    the tip)."""
    n_s = int(math.ceil(shape.s_max / ds_mm))
    s = (np.arange(n_s) + 0.5) * ds_mm
    rho, z, _, _ = shape.profile(s)
    th = (np.arange(n_angle) + 0.5) * (2 * math.pi / n_angle)
    x = np.cos(th)[:, None] * rho[None, :]
    y = np.sin(th)[:, None] * rho[None, :]
    R = shape.radius_mm
    m = (x > 0) & (z[None, :] > 1e-9) & (z[None, :] <= ap_mm)
    if ae_mm < 2 * R:
        lateral = -y if down else y
        m &= lateral >= R - ae_mm
    return np.ascontiguousarray(m)


@dataclass(frozen=True)
class ImmersionChoice:
    direction_deg: float
    ae_mm: float
    deflection_per_mrr: float  # mm per (mm³/s)
    mean_force_world_N: np.ndarray
    candidates_ae_mm: np.ndarray
    candidates_metric: np.ndarray


def mean_cut_force_tool(model, shape, ae_mm: float, ap_mm: float, down: bool,
                        fz_mm: float, rpm: float) -> np.ndarray:
    """Mean force over one revolution (tool axes with +x along the feed), N."""
    n_rev_s = rpm / 60.0
    v = fz_mm * model.n_flutes * n_rev_s
    m = straight_cut_map(shape, ae_mm, ap_mm, down, ds_mm=model.ds_mm)
    block = model.new_block()
    model.evaluate(m, block, v_trans_mm_s=(v, 0.0, 0.0), n_rev_s=n_rev_s)
    return block.force_N.mean(axis=0)


def choose_immersion(model, shape, C3: np.ndarray, feed_dir_world: np.ndarray,
                     tool_axis_world: np.ndarray, ap_mm: float, fz_mm: float, rpm: float,
                     down: bool = True, ae_candidates_mm: np.ndarray | None = None
                     ) -> ImmersionChoice:
    """The radial depth for one feed direction that minimises the TCP deflection per unit
    material removal rate, |C·F(a_e)| / (a_e a_p v_f): it turns the mean force towards the
    robot's stiff direction (the paper's Fig. 6), without starving the cut."""
    E = cut_frame(feed_dir_world, tool_axis_world)
    R3 = np.column_stack([E, np.asarray(tool_axis_world) / np.linalg.norm(tool_axis_world)])
    D = 2 * shape.radius_mm
    cands = (np.linspace(0.1, 1.0, 10) * D if ae_candidates_mm is None
             else np.asarray(ae_candidates_mm, dtype=np.float64))
    v_f = fz_mm * model.n_flutes * rpm / 60.0
    metric = np.empty(len(cands))
    forces = []
    for i, ae in enumerate(cands):
        F = R3 @ mean_cut_force_tool(model, shape, float(ae), ap_mm, down, fz_mm, rpm)
        forces.append(F)
        metric[i] = float(np.linalg.norm(C3 @ F)) / (ae * ap_mm * v_f)
    i = int(np.argmin(metric))
    u = E[:, 0]
    return ImmersionChoice(math.degrees(math.atan2(u[1], u[0])) % 360.0, float(cands[i]),
                           float(metric[i]), forces[i], cands, metric)


def _modal_basis_function(robot, q, measured_frf, world_R_workpiece, E3, feed_angle_rad,
                          tool_frf=None):
    """A function of the damping ratio giving the TCP's modes in the cut frame E3 (a
    :class:`robomill.cutting.semidiscrete.ModalBasis`) for the semi-discretisation: the
    robot model's elastic modes at q (with a spindle-tool file's, ``tool_frf``:
    :func:`robomill.cutting.receptance.robot_tool_basis`); a modal file's modes (their own
    damping, the argument ignored); a measured 2x2 CSV's by a modal fit
    (:func:`fit_modes_2x2`, x, y of the measurement taken as world axes, turned by the feed
    angle like the in-plane block)."""
    from robomill.cutting import ModalBasis, fit_modes_2x2
    from robomill.errors import InputError
    if measured_frf is None:
        from robomill.cutting import robot_tool_basis
        from robomill.robot import elastic_modes
        R_tcp = robot.fk(q)[:3, :3]

        def basis(z):
            modes = elastic_modes(robot, q, z)
            return robot_tool_basis(modes, R_tcp, robot.tool_length_mm, tool_frf).rotated(E3)
        return basis
    if hasattr(measured_frf, "modes"):
        R = np.asarray(world_R_workpiece, dtype=np.float64)
        mb = ModalBasis.from_stiffness([md.frequency_hz for md in measured_frf.modes],
                                       [md.damping_ratio for md in measured_frf.modes],
                                       [md.stiffness_N_per_mm for md in measured_frf.modes],
                                       [R @ md.direction_workpiece for md in measured_frf.modes])
        return lambda z: mb.rotated(E3)
    c, s = math.cos(feed_angle_rad), math.sin(feed_angle_rad)
    E = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    try:
        mb = fit_modes_2x2(measured_frf.frequencies_hz, measured_frf.H).rotated(E)
    except ValueError as e:
        # the measured file's fault, not the job's: name the FRF file
        raise InputError(f"no modal fit of the measured FRF for the semi-discretised lobes "
                         f"(light immersion): {e}", file=measured_frf.source or None,
                         expected="an FRF with a resonance peak inside its band, or a modal "
                                  "file (--frf modes.toml)") from None
    return lambda z: mb


# ---- the design stage -------------------------------------------------------------------

@dataclass(frozen=True)
class DesignOptions:
    """Options of :func:`design_job` (defaults documented in docs/design.md).

    The speed range defaults to the programmed speed ±20 % (the CAM programmer's choice for
    the tool and the surface, which robomill fine-tunes), clipped to the spindle's range."""

    voxel_mm: float = 0.25
    bin_deg: float = 10.0
    rpm_min: float | None = None
    rpm_max: float | None = None
    speed_band: float = 0.2
    spindle_min_rpm: float = 1000.0
    spindle_max_rpm: float = 24000.0
    safety: float = 0.8
    damping_ratio: float | None = None
    poses_per_direction: int = 3
    n_rpm: int = 1000
    min_bin_fraction: float = 0.01
    damping_band: tuple[float, ...] = (0.02, 0.10)  # modal damping ratios of the band
    sd_threshold: float = 0.2   # semi-discretisation below this a_e/D (docs/design.md)
    sd_speeds: int = 41         # speeds at which the semi-discretisation is solved


@dataclass(frozen=True)
class DirectionCase:
    direction_deg: float
    length_mm: float
    ae_mm: float
    down: bool
    lines: tuple[int, ...]
    axes_deg: tuple[tuple[float, ...], ...]
    lobes: tuple[Lobes, ...]
    b_cr_mm: float = math.nan
    band_lobes: tuple = ()          # per damping ratio of the band: the lobes at the poses
    b_cr_band_mm: tuple = ()        # per damping ratio of the band: b_cr at the speed
    method: str = "zero-order"      # or "semi-discretisation" (a_e/D below the threshold)
    sd_band: tuple = ()             # semi-discretisation: per pose, a function (zeta, rpm) -> b_cr


@dataclass(frozen=True)
class DesignResult:
    spindle_rpm: float
    programmed_rpm: float
    feed_per_tooth_mm: float
    feed_mm_min: float
    feed_scale: float
    ap_max_mm: float
    b_cr_min_mm: float
    rpm_range: tuple[float, float]
    occupancy: Occupancy
    cases: tuple[DirectionCase, ...]
    ae_by_direction: dict
    stability_reserve: tuple[dict, ...]
    findings: tuple
    warnings: tuple[str, ...]
    flutes: int
    diameter_mm: float
    material: str
    kt_N_per_mm2: float
    kr: float
    damping_ratio: float | None = None   # of the robot model's FRF (None: measured FRF)
    damping_band: tuple = ()             # ratios of the band (empty: measured FRF)
    b_cr_min_band_mm: tuple = ()         # b_cr,min at the design's speed per ratio
    damping_warning: str | None = None   # set when no measured FRF was given
    structure: str = ""                  # which modes the lobes model (structure_note)


def _fz_program(tp, flutes: int) -> tuple[float, float]:
    """(programmed rpm, feed per tooth) of the feed moves, weighted by length."""
    from robomill.toolpath import KIND_FEED
    seg = tp.segment_lengths_mm()
    feed = (tp.kind == KIND_FEED) & (seg > 0) & (tp.spindle_rpm > 0)
    if not feed.any():
        raise ValueError("no feed moves with the spindle on")
    w = seg[feed]
    rpm = float(np.average(tp.spindle_rpm[feed], weights=w))
    fz = tp.feed_mm_min[feed] / (tp.spindle_rpm[feed] * flutes)
    return rpm, float(np.average(fz, weights=w))


def cut_side_exact(axis, x_ref, velocity_mm_s, mid_rad, idx) -> np.ndarray:
    """The side of the cut of each volume step ``idx``: (v_tool x z) . r with v_tool the
    step's velocity in its tool frame (:func:`robomill.stock.tool_frame`) and r the unit
    vector at the engaged arc's middle ``mid_rad`` (tool frame): > 0 right of the feed
    (down milling with M03), one step at a time (the slow twin of :func:`cut_side`)."""
    from robomill.stock import tool_frame
    out = np.zeros(len(idx))
    for n, i in enumerate(idx):
        F = tool_frame(axis[i], x_ref[i])
        vt = F.T @ velocity_mm_s[i]
        r = np.array([math.cos(mid_rad[i]), math.sin(mid_rad[i]), 0.0])
        out[n] = np.cross(vt, [0.0, 0.0, 1.0]) @ r  # > 0: right of the feed
    return out


def cut_side(axis, x_ref, velocity_mm_s, mid_rad, engaged) -> np.ndarray:
    """:func:`cut_side_exact` of every ``engaged`` step at once (0 elsewhere), as arrays:
    with the tool frame's x (x_ref made orthogonal to the unit axis z) and y = z x x,
    (v_tool x z) . r = (y . v) cos(mid) - (x . v) sin(mid). The same numbers to rounding
    (design uses only the sign of sums of them: :func:`down_milling`)."""
    idx = np.flatnonzero(engaged)
    side = np.zeros(len(engaged))
    if not len(idx):
        return side
    z = np.asarray(axis, dtype=np.float64)[idx]
    z = z / np.linalg.norm(z, axis=1)[:, None]
    x = np.asarray(x_ref, dtype=np.float64)[idx]
    x = x - np.sum(x * z, axis=1)[:, None] * z
    nx = np.linalg.norm(x, axis=1)
    if not np.all(nx > 1e-9):  # tool_frame's error, with its message
        k = int(idx[np.flatnonzero(~(nx > 1e-9))[0]])
        cut_side_exact(axis, x_ref, velocity_mm_s, mid_rad, [k])
    x = x / nx[:, None]
    y = np.cross(z, x)
    v = np.asarray(velocity_mm_s, dtype=np.float64)[idx]
    m = np.asarray(mid_rad, dtype=np.float64)[idx]
    side[idx] = np.sum(y * v, axis=1) * np.cos(m) - np.sum(x * v, axis=1) * np.sin(m)
    return side


DOWN_TIE = 1e-9
"""Where the sum of side x a_e that decides up or down milling is within this fraction of
the sum of its terms' magnitudes (far above the rounding of :func:`cut_side`, ~1e-15),
:func:`cut_side_exact`'s values decide (the former computation, so its decision)."""


def down_milling(side: np.ndarray, ae_mm: np.ndarray, idx: np.ndarray, exact) -> bool:
    """Down milling (the cut right of the feed, M03) of the steps ``idx``: sum(side a_e)
    >= 0, with ``exact(idx)`` the side by :func:`cut_side_exact` where the sum is a near
    tie (:data:`DOWN_TIE`)."""
    p = side[idx] * ae_mm[idx]
    total = np.sum(p)
    if abs(total) <= DOWN_TIE * np.sum(np.abs(p)):
        total = np.sum(exact(idx) * ae_mm[idx])
    return bool(total >= 0)


SHANK_CONTACT_VOXELS = 10
"""Material the shank removes, in voxels of one volume step, beyond which a feed move cuts
deeper than the flutes (a few voxels are the sweep's discretisation at the flute end)."""


def shank_contact(tp, shape, removed_mm3: np.ndarray, steps, fresh_grid) -> list:
    """Findings where the tool cuts deeper than its flutes: the same program machined with
    the flutes alone (no shank) on ``fresh_grid``; where the full envelope (flutes and shank)
    removes more material in a feed step, the shank is in the material. One error finding
    at the first such move's APT line, with the flute length and where it was read."""
    import dataclasses as dc

    from robomill.errors import Finding
    from robomill.process import remove_steps
    if shape.shank_length_mm <= 0:
        return []
    flutes = dc.replace(shape, shank_length_mm=0.0)
    # the same steps swept by the flutes alone (machine_toolpath's removal without its maps)
    alone = remove_steps(fresh_grid, flutes, steps)
    extra = removed_mm3 - alone
    tol = SHANK_CONTACT_VOXELS * fresh_grid.voxel_mm ** 3
    bad = np.flatnonzero(steps.feed & (extra > tol))
    if not len(bad):
        return []
    k = int(bad[0])
    tools = tp.tools
    src = None
    if tools:
        ti = int(tp.tool_index[steps.move[k]])
        src = getattr(tools[ti], "flute_length_source", None) if ti >= 0 else None
    return [Finding("deeper_than_flutes", (
        f"the cut is deeper than the tool's flutes ({shape.flute_length_mm:g} mm"
        + (f", from {src}" if src else ", the tool library's or the default value")
        + f"): the shank removes {extra[bad].sum():.1f} mm^3 over {len(bad)} volume steps "
        f"from here on"), int(tp.line[steps.move[k]]))]


class MaterialDepth:
    """The axial depth a_p of each move from its engagement maps (the stock as the earlier
    moves left it; ``machine_toolpath``'s ``on_chunk`` hook): the axial extent of the map
    rows that cut. A map finds material up to one voxel outside the tool (the sample
    offset, robomill/stock/engagement.py), so a flank passing along a wall that an earlier
    pass of the same tool left shows material in a narrow band of angles at its side,
    acos(R / (R + h)) wide, although it removes nothing there; a lateral row counts only
    where its engaged arc is wider than that band plus ``slack_bins`` angle bins. Rows of
    the bottom and the corner count wherever they hold material."""

    def __init__(self, shape, voxel_mm: float, n_moves: int, slack_bins: int = 2) -> None:
        from robomill.stock import EngagementConfig
        cfg = EngagementConfig()
        ns = cfg.n_s(shape)
        rho, _, nr, nz = shape.profile((np.arange(ns) + 0.5) * cfg.s_step_mm)
        _, self.zedge, _, _ = shape.profile(np.arange(ns + 1) * cfg.s_step_mm)
        self.lateral = (nr == 1.0) & (nz == 0.0)
        h = cfg.offset_mm(voxel_mm)
        R = float(shape.radius_mm)
        band = math.acos(R / (R + h))
        self.min_bins = int(math.ceil(band / cfg.angle_step_rad)) + int(slack_bins)
        self.ap_mm = np.zeros(n_moves)

    def __call__(self, shape, steps, chunk) -> None:
        from ._kernels import engaged_bins
        m = chunk.material  # (k, n_angle, n_s)
        if m.shape[0] == 0:
            return
        nbins = np.empty((m.shape[0], m.shape[2]), dtype=np.int64)
        engaged_bins(np.ascontiguousarray(m), nbins)  # (k, n_s) engaged angle bins per row
        cuts = np.where(self.lateral[None, :], nbins > self.min_bins, nbins > 0)
        any_row = cuts.any(axis=1)
        j_lo = np.argmax(cuts, axis=1)
        j_hi = cuts.shape[1] - 1 - np.argmax(cuts[:, ::-1], axis=1)
        z_lo = np.minimum(self.zedge[j_lo], self.zedge[j_lo + 1])
        z_hi = np.maximum(self.zedge[j_hi], self.zedge[j_hi + 1])
        ap = np.where(any_row, z_hi - z_lo, 0.0)
        mv = steps.move[chunk.first:chunk.first + m.shape[0]]
        np.maximum.at(self.ap_mm, mv, ap)


def design_job(tp, world_T_workpiece: np.ndarray, tool_rotation_rad: float, robot, material,
               options: DesignOptions = DesignOptions(), base_dir=None,
               measured_frf=None, tool_frf=None) -> DesignResult:
    """Design speed, depth and immersion for the toolpath ``tp`` placed at
    ``world_T_workpiece`` (see the module docstring and docs/design.md).

    Engagement along the path comes from the voxel model (``options.voxel_mm``); each
    occupied feed direction gets the lobes at up to ``poses_per_direction`` poses where it
    occurs (simulated TCP FRF), with its largest radial depth and its side (up or down
    milling). Raises UnsafeJobError when a pose is unreachable.

    ``measured_frf``: a :class:`robomill.robot.dynamics.MeasuredFRF` (2×2 in the x, y axes of its
    measurement, taken as world axes with the tool along Z) or a
    :class:`robomill.robot.dynamics.ModalFRF` (modes in the workpiece frame) used for every pose
    instead of the simulated one. ``tool_frf``: a spindle-tool file
    (:class:`robomill.cutting.receptance.SpindleToolFRF`) coupled onto the robot model's FRF
    at every pose (not with ``measured_frf``, which holds the spindle and tool already)."""
    from robomill.stock import machine_toolpath
    from robomill.errors import Finding, InputError, UnsafeJobError
    from robomill.robot import elastic_modes
    from robomill.cutting import flute_segments
    from robomill.cutting import ForceModel
    from robomill.robot import solve_ik_tool_axis
    from robomill.sampling import sample_path
    from robomill.cutting import resolve_cutter
    from robomill.toolpath import KIND_FEED
    from robomill.stock import VoxelGrid
    from robomill.cutting import (critical_depth, directional_table,
                                               dominant_modes, semidiscrete_lobes)
    from robomill.cutting import robot_tool_frf, structure_note

    if measured_frf is not None and tool_frf is not None:
        raise InputError("a spindle-tool FRF couples onto the robot model's FRF; a measured "
                         "TCP FRF already contains the spindle and tool: give one of the two",
                         file=getattr(tool_frf, "source", None))
    if tp.stock is None:
        raise InputError("the job has no stock: design needs the engagement along the path",
                         file=tp.source, expected="a `$$ robomill stock box|stl ...` annotation")
    used = sorted(set(int(i) for i in tp.tool_index[tp.kind == KIND_FEED] if i >= 0))
    if len(used) != 1:
        raise InputError(f"design handles jobs with one cutter; this one uses {len(used)}",
                         file=tp.source, expected="one CUTTER for all feed moves")
    spec, warnings = resolve_cutter(tp.tools[used[0]])
    shape = spec.shape()
    warnings = list(warnings)
    kt, kr = lobe_coefficients(material.coefficients)
    B_cache: dict = {}
    zeta_nominal = (robot.description.damping_ratio if options.damping_ratio is None
                    else float(options.damping_ratio))
    band = tuple(float(z) for z in options.damping_band) if measured_frf is None else ()
    try:
        rpm_prog, fz = _fz_program(tp, spec.flutes)
    except ValueError as e:
        raise InputError(str(e), file=tp.source) from None
    lo = options.rpm_min if options.rpm_min is not None else rpm_prog * (1 - options.speed_band)
    hi = options.rpm_max if options.rpm_max is not None else rpm_prog * (1 + options.speed_band)
    lo, hi = max(lo, options.spindle_min_rpm), min(hi, options.spindle_max_rpm)
    fixed = options.rpm_min is not None and options.rpm_min == options.rpm_max
    if not (lo < hi or (fixed and lo == hi)):
        raise InputError(f"empty spindle speed range {lo:g}..{hi:g} 1/min",
                         expected=f"a range inside the spindle's {options.spindle_min_rpm:g}.."
                                  f"{options.spindle_max_rpm:g} 1/min, or one speed "
                                  "(--rpm-min = --rpm-max)")
    glo, ghi = _lobe_speeds(lo, hi, options)
    W = np.asarray(world_T_workpiece, dtype=np.float64)
    R, t = W[:3, :3], W[:3, 3]

    grid = VoxelGrid.from_stock(tp.stock, base_dir, options.voxel_mm)
    cut_depth = MaterialDepth(shape, options.voxel_mm, len(tp))
    mach = machine_toolpath(grid, tp, [shape], on_chunk=cut_depth)
    steps, stats = mach.steps, mach.stats
    deeper = shank_contact(tp, shape, stats.removed_mm3, steps,
                           VoxelGrid.from_stock(tp.stock, base_dir, options.voxel_mm))
    if deeper:
        raise UnsafeJobError("design: the cut is deeper than the tool's flutes", deeper)
    engaged = steps.feed & (stats.cells > 0) & (np.linalg.norm(steps.velocity_mm_s, axis=1) > 0)
    v_w = steps.velocity_mm_s @ R.T
    ax_w = steps.axis1 @ R.T
    u, lateral = feed_direction(v_w, ax_w)
    ang = np.degrees(np.arctan2(u[:, 1], u[:, 0])) % 360.0
    n_bins = int(round(360.0 / options.bin_deg))
    bins = np.floor((ang + 0.5 * options.bin_deg) / options.bin_deg).astype(int) % n_bins
    # side of the cut: the engaged arc's middle, right (down milling, M03) or left of the feed
    mid = 0.5 * (stats.arc_start_rad + stats.arc_end_rad)
    side = cut_side(steps.axis1, steps.x_ref, steps.velocity_mm_s, mid, engaged)
    samples = sample_path(tp, 1.0)
    occ = occupancy_map(samples.position_mm, samples.tool_axis, samples.kind == KIND_FEED, R,
                        options.bin_deg)
    total = float(occ.length_mm.sum())
    occupied = [int(b) for b in np.flatnonzero(occ.length_mm > options.min_bin_fraction * total)]
    engaged_bins = [b for b in occupied if np.any(engaged & lateral & (bins == b))]
    if not engaged_bins:
        raise InputError("the toolpath never engages the stock with a lateral feed",
                         file=tp.source, expected="feed moves that cut the annotated stock")

    prev_axes = None
    cases = []
    for b in engaged_bins:
        idx = np.flatnonzero(engaged & lateral & (bins == b))
        pick = np.unique(np.linspace(0, len(idx) - 1, options.poses_per_direction).round()
                         .astype(int))
        ae = float(min(stats.ae_mm[idx].max(), shape.radius_mm * 2))
        down = down_milling(side, stats.ae_mm, idx, lambda ix: cut_side_exact(
            steps.axis1, steps.x_ref, steps.velocity_mm_s, mid, ix))
        lobes, axes, lines = [], [], []
        band_lobes = [[] for _ in band]
        use_sd = ae / (2 * shape.radius_mm) < options.sd_threshold
        sd_band = []
        for j in idx[pick]:
            p_w = R @ steps.c1[j] + t
            res = solve_ik_tool_axis(robot, p_w, ax_w[j], tool_rotation_rad)
            line = int(tp.line[steps.move[j]])
            if not res.reachable:
                raise UnsafeJobError("design: a pose of the placed toolpath is unreachable",
                                     [Finding("unreachable", res.reason or "unreachable", line)])
            sol = res.solutions[0] if prev_axes is None else res.closest(prev_axes)
            prev_axes = sol.axes_rad
            st_, ex_ = immersion_angles(ae, 2 * shape.radius_mm, down)
            key = (st_, ex_)
            if key not in B_cache:
                B_cache[key] = tool_directional_factor(material.coefficients, 2 * shape.radius_mm,
                                                       spec.flutes, spec.helix_deg, st_, ex_,
                                                       hand=spec.hand)
            B = B_cache[key]
            E3 = cut_frame3(v_w[j], ax_w[j])
            if use_sd:
                if ("sd",) + key not in B_cache:
                    B_cache[("sd",) + key] = directional_table(
                        material.coefficients, 2 * shape.radius_mm, spec.flutes,
                        spec.helix_deg, st_, ex_, hand=spec.hand)
                table = B_cache[("sd",) + key]
                basis_of = _modal_basis_function(robot, sol.q, measured_frf, R, E3,
                                                 math.atan2(u[j, 1], u[j, 0]), tool_frf)
                lobes.append(semidiscrete_lobes(table, dominant_modes(basis_of(zeta_nominal)),
                                                rpm_min=glo, rpm_max=ghi, n_rpm=options.n_rpm,
                                                n_sd=options.sd_speeds))
                sd_band.append((table, basis_of))
            elif measured_frf is None:
                R_tcp = robot.fk(sol.q)[:3, :3]
                for b_i, z in enumerate((zeta_nominal, *band)):
                    modes = elastic_modes(robot, sol.q, z)
                    freq, H_tcp = robot_tool_frf(modes, R_tcp, robot.tool_length_mm, tool_frf)
                    lb = directional_lobes(freq, project_frf(H_tcp, E3), B,
                                           spec.flutes, rpm_min=glo, rpm_max=ghi,
                                           n_rpm=options.n_rpm)
                    (lobes if b_i == 0 else band_lobes[b_i - 1]).append(lb)
            elif hasattr(measured_frf, "modes"):
                freq = frf_grid([md.frequency_hz for md in measured_frf.modes],
                                [md.damping_ratio for md in measured_frf.modes])
                lobes.append(directional_lobes(freq, project_frf(measured_frf.frf_world(freq, R),
                                                                 E3), B, spec.flutes,
                                               rpm_min=glo, rpm_max=ghi, n_rpm=options.n_rpm))
            else:  # a 2x2 FRF: the in-plane block (no axial row)
                freq = measured_frf.frequencies_hz
                H2 = planar_frf(measured_frf.H, math.atan2(u[j, 1], u[j, 0]))
                lobes.append(directional_lobes(freq, H2, B[:2, :2], spec.flutes, rpm_min=glo,
                                               rpm_max=ghi, n_rpm=options.n_rpm))
            axes.append(tuple(float(x) for x in sol.axes_deg))
            lines.append(line)
        cases.append(DirectionCase(float(occ.centers_deg[b]), float(occ.length_mm[b]), ae, down,
                                   tuple(lines), tuple(axes), tuple(lobes),
                                   band_lobes=tuple(tuple(x) for x in band_lobes),
                                   method="semi-discretisation" if use_sd else "zero-order",
                                   sd_band=tuple(sd_band)))
    all_lobes = [lb for c in cases for lb in c.lobes]
    speed = choose_speed(all_lobes, lo, hi)
    i_rpm = int(np.argmin(np.abs(all_lobes[0].rpm - speed.rpm)))
    def band_at_speed(c):
        if c.method == "semi-discretisation":  # the band at the chosen speed only
            return tuple(float(min(critical_depth(tab, dominant_modes(bf(z)), speed.rpm)
                                   for tab, bf in c.sd_band)) for z in band)
        return tuple(float(min(lb.a_lim_mm[i_rpm] for lb in bl)) for bl in c.band_lobes)

    cases = [DirectionCase(c.direction_deg, c.length_mm, c.ae_mm, c.down, c.lines, c.axes_deg,
                           c.lobes, float(min(lb.a_lim_mm[i_rpm] for lb in c.lobes)),
                           c.band_lobes, band_at_speed(c), c.method, c.sd_band)
             for c in cases]
    b_cr_min = float(min(c.b_cr_mm for c in cases))
    b_cr_band = tuple(float(min(c.b_cr_band_mm[i] for c in cases)) for i in range(len(band)))
    damping_warning = None
    if measured_frf is None:
        span = ", ".join(f"{100 * z:g} %: {b:.2f} mm" for z, b in zip(band, b_cr_band))
        damping_warning = (f"no measured FRF: the critical depth {b_cr_min:.2f} mm rests on the "
                        f"assumed modal damping {100 * zeta_nominal:g} % of the robot model "
                        f"(over the damping band {span}); measure the TCP FRF (--frf)")
    ap_max = options.safety * b_cr_min

    # stability reserve of every cutting move: b_cr of its direction / its deepest a_p
    by_bin = {int(round(c.direction_deg / options.bin_deg)) % n_bins: c for c in cases}
    reserve, findings = [], []
    for m in np.unique(steps.move[engaged]):
        sel = engaged & (steps.move == m)
        ap = float(cut_depth.ap_mm[m])
        if ap <= 0:
            continue
        bm = np.bincount(bins[sel], minlength=n_bins)
        case = by_bin.get(int(np.argmax(bm)))
        if case is None:  # a direction too rare for the occupancy threshold: the worst case
            case = min(cases, key=lambda c: c.b_cr_mm)
        sr = case.b_cr_mm / ap
        line = int(tp.line[m])
        reserve.append({"line": line, "ap_mm": ap, "b_cr_mm": case.b_cr_mm,
                        "direction_deg": case.direction_deg, "stability_reserve": sr})
        if sr < 1.0:
            findings.append(Finding(
                "chatter", f"a_p {ap:.2f} mm exceeds the critical depth {case.b_cr_mm:.2f} mm "
                f"of feed direction {case.direction_deg:.0f} deg at {speed.rpm:.0f} 1/min "
                f"(stability reserve {sr:.2f})", line))

    # radial immersion by feed direction (deflection per material removal rate)
    model = ForceModel(flute_segments(shape, spec.flutes, spec.helix_deg, hand=spec.hand),
                       material.coefficients)
    ae_by_dir = {}
    for c in cases:
        q = robot.q_from_axes(np.radians(c.axes_deg[0]))
        C3 = robot.compliance(q)[:3, :3]
        th = math.radians(c.direction_deg)
        fd = np.array([math.cos(th), math.sin(th), 0.0])
        ax0 = -robot.fk(q)[:3, 0]
        try:
            ch = choose_immersion(model, shape, C3, fd, ax0,
                                  min(ap_max, shape.flute_length_mm), fz, speed.rpm, down=True)
        except ValueError:
            continue
        ae_by_dir[f"{c.direction_deg:g}"] = ch.ae_mm
    feed_scale = speed.rpm / rpm_prog
    return DesignResult(speed.rpm, rpm_prog, fz, fz * spec.flutes * speed.rpm, feed_scale,
                        ap_max, b_cr_min, (lo, hi), occ, tuple(cases), ae_by_dir,
                        tuple(reserve), tuple(findings), tuple(warnings), spec.flutes,
                        2 * shape.radius_mm, material.name, kt, kr,
                        zeta_nominal if measured_frf is None else None, band, b_cr_band,
                        damping_warning,
                        structure_note(tool_frf, measured=measured_frf is not None))


# ---- a designed roughing path for a pocket target -------------------------------------

@dataclass(frozen=True)
class PocketDesign:
    apt_text: str
    summary: dict


def _pocket_deflection(text: str, C3: np.ndarray, world_R_workpiece: np.ndarray,
                       voxel_mm: float, source: str) -> dict:
    """Mean and max TCP deflection |C·F| over the cutting samples of a generated program
    (forces from the voxel and force models every 1 mm; C at the pocket's centre), and its
    machining time."""
    from robomill.apt import parse_apt
    from robomill.process import mean_wrenches_along_path
    from robomill.sampling import sample_path
    from robomill.toolpath import KIND_FEED
    tp = parse_apt(text, source=source)
    s = sample_path(tp, 1.0)
    mw = mean_wrenches_along_path(tp, s, voxel_mm=voxel_mm)
    cut = mw.cutting
    F_w = mw.force_N @ world_R_workpiece.T
    d = np.linalg.norm(F_w @ C3.T, axis=1)
    seg = tp.segment_lengths_mm()
    feed = tp.kind == KIND_FEED
    t = float(np.sum(seg[feed] / tp.feed_mm_min[feed]) * 60.0)
    return {"mean_deflection_mm": float(d[cut].mean()) if cut.any() else 0.0,
            "max_deflection_mm": float(d[cut].max()) if cut.any() else 0.0,
            "machining_time_s": t, "cutting_samples": int(cut.sum())}


def design_pocket(target, tp, world_T_workpiece: np.ndarray, tool_rotation_rad: float, robot,
                  material, spindle_rpm: float, feed_per_tooth_mm: float,
                  options: DesignOptions = DesignOptions(), library=None) -> PocketDesign:
    """The designed roughing path of a ``$$ robomill target pocket`` (robomill/design/pocketgen.py):
    the tool by the smallest inner radius, a_e per raster direction by deflection per
    material removal rate at the pocket's centre pose (the zigzag's passes alternate up and
    down milling), a_p = safety x the critical depth of those cuts at the design's speed;
    compared with the same path at a uniform a_e = D/2."""
    from robomill.errors import UnsafeJobError, Finding
    from robomill.robot import elastic_modes
    from robomill.cutting import flute_segments
    from robomill.cutting import ForceModel
    from robomill.robot import solve_ik_tool_axis
    from .pocketgen import pocket_apt, pocket_path, select_tool
    from robomill.cutting import load_tool_library

    lib = load_tool_library() if library is None else library
    tool = select_tool(target, lib)
    shape = tool.shape()
    W = np.asarray(world_T_workpiece, dtype=np.float64)
    R = W[:3, :3]
    lo, hi = np.array(target.min_mm), np.array(target.max_mm)
    centre = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])])
    axis_w = R @ np.array([0.0, 0.0, 1.0])
    res = solve_ik_tool_axis(robot, R @ centre + W[:3, 3], axis_w, tool_rotation_rad)
    if not res.reachable:
        raise UnsafeJobError("design: the pocket's centre is unreachable",
                             [Finding("unreachable", res.reason or "", target.line)])
    q = res.solutions[0].q
    C3 = robot.compliance(q)[:3, :3]
    model = ForceModel(flute_segments(shape, tool.flutes, tool.helix_deg, hand=tool.hand),
                       material.coefficients)
    depth = float(hi[2] - lo[2])
    ap0 = min(depth, shape.flute_length_mm, tool.diameter_mm)
    modes = elastic_modes(robot, q, options.damping_ratio)
    freq = frf_grid(modes.frequencies_hz, modes.damping_ratio)
    H3 = modes.frf(freq)
    kt, kr = lobe_coefficients(material.coefficients)
    lo_rpm, hi_rpm = spindle_rpm * 0.999, spindle_rpm * 1.001
    rasters = {}
    for name, u in (("x", np.array([1.0, 0, 0])), ("y", np.array([0.0, 1, 0]))):
        fwd, back = R @ u, -(R @ u)
        a = choose_immersion(model, shape, C3, fwd, axis_w, ap0, feed_per_tooth_mm, spindle_rpm,
                             down=False)
        b = choose_immersion(model, shape, C3, back, axis_w, ap0, feed_per_tooth_mm,
                             spindle_rpm, down=True)
        cand = a.candidates_ae_mm
        metric = 0.5 * (a.candidates_metric + b.candidates_metric)
        i = int(np.argmin(metric))
        ae = float(cand[i])
        b_cr = math.inf
        for fd, down in ((fwd, False), (back, True)):
            lb = case_lobes(H3, freq, fd, axis_w, material.coefficients, tool.flutes, ae,
                            tool.diameter_mm, down, lo_rpm, hi_rpm, n_rpm=3,
                            helix_deg=tool.helix_deg, hand=tool.hand)
            b_cr = min(b_cr, float(lb.a_lim_mm[1]))
        rasters[name] = {"ae_mm": ae, "deflection_per_mrr": float(metric[i]), "b_cr_mm": b_cr,
                         "direction_world_deg": float(math.degrees(math.atan2(fwd[1], fwd[0])) % 360)}
    best = min(rasters, key=lambda k: rasters[k]["deflection_per_mrr"])
    r = rasters[best]
    ap = float(min(options.safety * r["b_cr_mm"], shape.flute_length_mm, depth))
    feed = feed_per_tooth_mm * tool.flutes * spindle_rpm
    stock_lines = [f"$$ robomill stock box " + ",".join(f"{v:g}" for v in (*b.min_mm, *b.max_mm))
                   for b in (tp.stock.boxes if tp.stock else ())]
    if not stock_lines:
        from robomill.errors import InputError
        raise InputError("a pocket target needs a stock of boxes", file=tp.source)
    designed = pocket_path(target, tool, ap, r["ae_mm"], best)
    uniform = pocket_path(target, tool, ap, 0.5 * tool.diameter_mm, best)
    comments = [f"robomill design: roughing of the pocket target of line {target.line}",
                f"tool {tool.name} (smallest inner radius {target.corner_radius_mm:g} mm), "
                f"{spindle_rpm:.0f} 1/min, f_z {feed_per_tooth_mm:.4f} mm",
                f"a_p {designed.ap_mm:.3f} mm (<= {options.safety:g} x b_cr {r['b_cr_mm']:.3f} mm), "
                f"a_e {designed.ae_mm:.3f} mm, passes along workpiece {best}"]
    text = pocket_apt(designed, target, tool, stock_lines, material.name, spindle_rpm, feed,
                      tp.partno or "POCKET", comments)
    text_u = pocket_apt(uniform, target, tool, stock_lines, material.name, spindle_rpm, feed,
                        tp.partno or "POCKET", ["uniform a_e = D/2 (for comparison)"])
    cmp_d = _pocket_deflection(text, C3, R, options.voxel_mm, "designed pocket")
    cmp_u = _pocket_deflection(text_u, C3, R, options.voxel_mm, "uniform pocket")
    summary = {"target_line": target.line, "tool": tool.name, "diameter_mm": tool.diameter_mm,
               "raster": best, "rasters": rasters, "ap_mm": designed.ap_mm,
               "ae_mm": designed.ae_mm, "layers": designed.layers,
               "passes_per_layer": designed.passes_per_layer, "spindle_rpm": spindle_rpm,
               "feed_mm_min": feed, "designed": cmp_d,
               "uniform_half_diameter": {**cmp_u, "ae_mm": uniform.ae_mm,
                                         "passes_per_layer": uniform.passes_per_layer}}
    return PocketDesign(text, summary)
