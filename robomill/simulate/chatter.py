"""A steady cut in place: the simulation's own force/dynamics loop (``_kernels.run_chunk``)
on one engagement map held for many revolutions, with a given modal model at the TCP.

This is the time-domain simulation stripped of the stock and the path: the map is the
material the flutes meet (the same for every tooth), the feed constant, the tool frame the
world frame. It serves the checks of the chatter physics (docs/simulate.md, "Chatter"):
a cut that grows without bound under the velocity coupling or the one-period chip stays
bounded with the regenerative chip and its surface memory, a slot beyond the critical
depth chatters to a bounded amplitude, and the boundary found from the growth of the
vibration (:func:`simulated_boundary`) matches the stability lobes, for one mode and for
the robot's modes at a pose (:func:`cut_frame_modes`).

Units: mm, N, s, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robomill.cutting import ForceModel, surface_predecessors

from . import _kernels as SK
from .simulation import zoh_transition

CHIP_MODES = {"regenerative": SK.CHIP_REGENERATIVE, "one-period": SK.CHIP_ONE_PERIOD,
              "velocity": SK.CHIP_VELOCITY, "none": SK.CHIP_NONE}


@dataclass(frozen=True)
class SteadyCut:
    """Time series of a steady cut: ``u`` (T, 6) TCP twist displacement, ``force`` (T, 3)
    on the tool (tool = world axes), ``phi`` (T,) spindle angle; ``steps_per_tooth``;
    ``feed_mm_tooth`` the feed per tooth it was cut with; ``capped`` the flute-segment
    chips capped at the cutter's radius (a runaway vibration)."""

    u: np.ndarray
    force: np.ndarray
    phi: np.ndarray
    steps_per_tooth: float
    feed_mm_tooth: float = 0.0
    capped: int = 0

    def spread(self, axis: int, window: tuple[float, float] = (0.8, 1.0)) -> float:
        """max - min of the once-per-tooth displacement along ``axis`` over the fraction
        ``window`` of the run."""
        s = self.tooth_samples(axis)
        n = len(s)
        seg = s[int(window[0] * n):max(int(window[1] * n), int(window[0] * n) + 2)]
        return float(seg.max() - seg.min())

    def tooth_samples(self, axis: int) -> np.ndarray:
        """The displacement along ``axis`` once per tooth period (a Poincaré section: a
        stable cut converges to one value, a chattering one does not)."""
        n = int(round(self.steps_per_tooth))
        return self.u[::n, axis]

    def growth(self, axis: int, first: tuple[float, float] = (0.2, 0.4),
               last: tuple[float, float] = (0.8, 1.0)) -> float:
        """Ratio of the spread (max - min) of the once-per-tooth displacement over the
        fraction ``last`` of the run to that over ``first``: > 1 means the vibration
        grows (unstable), < 1 that it dies out."""
        s = self.tooth_samples(axis)
        n = len(s)

        def spread(a, b):
            seg = s[int(a * n):max(int(b * n), int(a * n) + 2)]
            return float(seg.max() - seg.min())

        lo, hi = spread(*first), spread(*last)
        if lo > 0:
            return hi / lo
        return 0.0 if hi == 0 else math.inf  # no motion along this axis at all: 0


def steady_cut(fm: ForceModel, material: np.ndarray, rpm: float, feed_mm_tooth: float,
               feed_dir, omega_rad_s, zeta, b, n_rev: int, chip: str = "regenerative",
               phi0_rad: float = 0.0, eta0=None, deta0=None,
               h_max_mm: float | None = None) -> SteadyCut:
    """Run ``n_rev`` revolutions of the cut ``material`` (an engagement map, tool frame) at
    ``rpm`` with the feed per tooth ``feed_mm_tooth`` along the unit ``feed_dir`` (tool
    axes), the TCP's dynamics the modes ``omega_rad_s`` (m,), ``zeta`` (m,) with modal
    participation ``b`` (m, 6) (TCP twist = bᵀ η, modal force = b · wrench), starting at
    rest (or at the modal state ``eta0``, ``deta0``: the displacement the buffer starts
    from is then bᵀ eta0). ``chip``: "regenerative" (the chip against the surface the
    earlier teeth left), "one-period" (against the previous tooth only), "velocity" or
    "none" (as SimulationOptions). ``h_max_mm``: the regenerative chip's cap (default the
    cutter's radius, its flute segments' largest distance from the axis, as the
    simulation's)."""
    if chip not in CHIP_MODES:
        raise ValueError(f"chip {chip!r} must be one of {sorted(CHIP_MODES)}")
    if not (rpm > 0 and n_rev >= 1):
        raise ValueError("need rpm > 0 and n_rev >= 1")
    mat = np.ascontiguousarray(np.asarray(material, dtype=np.bool_))
    maps = mat[None]
    om = np.ascontiguousarray(np.atleast_1d(np.asarray(omega_rad_s, dtype=np.float64)))
    ze = np.ascontiguousarray(np.broadcast_to(np.asarray(zeta, dtype=np.float64), om.shape))
    bb = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(len(om), 6))
    spr = fm.steps_per_rev
    z = fm.n_flutes
    dtf = 60.0 / (rpm * spr)
    dt_chip = 60.0 / (rpm * z)
    T = int(n_rev) * spr
    A, g = zoh_transition(om, ze, dtf)
    fd = np.asarray(feed_dir, dtype=np.float64)
    fd = fd / np.linalg.norm(fd)
    v = np.ascontiguousarray((feed_mm_tooth / dt_chip * fd)[None])
    eye = np.eye(3)[None]
    n_s = mat.shape[1]
    s_bins = fm._s_bins(n_s)  # noqa: SLF001
    m = len(om)
    delay = spr / z
    out_force = np.zeros((T, 3))
    out_moment = np.zeros((T, 3))
    out_phi = np.zeros(T)
    out_u = np.zeros((T, 6))
    nseg = len(fm.segments)
    nb = int(math.floor(delay)) + 2
    e0 = np.zeros(m) if eta0 is None else np.array(eta0, dtype=np.float64).reshape(m)
    de0 = np.zeros(m) if deta0 is None else np.array(deta0, dtype=np.float64).reshape(m)
    tw = bb.T @ e0
    tv = bb.T @ de0
    h_max = (float(np.hypot(fm.segments.r[:, 0], fm.segments.r[:, 1]).max())
             if h_max_mm is None else float(h_max_mm))
    n_capped = np.zeros(1, np.int64)
    SK.run_chunk(
        maps, 0, np.array([T], np.int64), eye, eye, v, np.zeros((1, 3)),
        np.array([dt_chip]), np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1),
        fm._seg, s_bins, fm._flute, fm._coeffs, fm.h_min_mm, fm.ds_mm,  # noqa: SLF001
        fm._mode, 2.0 * math.pi / spr, False,  # noqa: SLF001
        np.ascontiguousarray(A[None]), np.ascontiguousarray(g[None]),
        np.ascontiguousarray(bb[None]), om[None].copy(), ze[None].copy(),
        np.eye(m)[None].copy(), True, CHIP_MODES[chip], delay,
        np.zeros((nb, 6)), np.zeros(SK.N_STATE_I, np.int64),
        np.array([float(phi0_rad)]), e0, de0, tw, tv,
        out_force, out_moment, out_phi, out_u,
        row_any=np.zeros(n_s, np.bool_), vt=np.zeros((1, 3)), vr=np.zeros((1, 3)),
        f1=np.zeros((1, 3)), tq1=np.zeros(1), fl1=np.zeros((1, z, 3)), ph1=np.zeros(1),
        m1=np.zeros((1, 3)), wrench=np.zeros(6), tmp=np.zeros(m),
        seg_c=np.zeros_like(fm._seg), sb_c=np.zeros_like(s_bins),  # noqa: SLF001
        fl_c=np.zeros_like(fm._flute),  # noqa: SLF001
        r_seg=np.ascontiguousarray(fm.segments.r, dtype=np.float64),
        r_c=np.zeros((nseg, 3)), seg_force=np.zeros((1, nseg, 3)),
        pred=surface_predecessors(fm._flute, z),  # noqa: SLF001
        surf_h=np.zeros((nb, nseg, 2)), surf_t=np.full((nb, nseg), -1, np.int64),
        id_c=np.zeros(nseg, np.int64), h_max=h_max, n_capped=n_capped,
        block=SK.CLASSIFY_BLOCK)
    return SteadyCut(out_u, out_force, out_phi, delay, float(feed_mm_tooth),
                     int(n_capped[0]))


def unstable(cut: SteadyCut, axes=(0, 1, 2)) -> bool:
    """The growth test of the stability boundary: along one of ``axes`` the vibration
    grows over the run (the once-per-tooth spread of the last fifth above that of 20–40 %
    of it), or it ends in a limit cycle with the tool leaving the cut (the spread of the
    last fifth above half the feed per tooth: the tool loses contact only where the
    vibration between two teeth reaches the chip, and a chatter that grew within the first
    revolutions and saturated there no longer grows). A stable cut started from its static
    deflection ends with a spread of micrometres."""
    return any(cut.growth(i) > 1.0 or cut.spread(i) > 0.5 * cut.feed_mm_tooth
               for i in axes)


def simulated_boundary(fm: ForceModel, shape, window: tuple[float, float], rpm: float,
                       feed_mm_tooth: float, feed_dir, omega_rad_s, zeta, b, lo_mm: float,
                       hi_mm: float, *, n_rev: int = 50, iters: int = 10, axes=(0, 1, 2),
                       chip: str = "regenerative", start: str = "static") -> float:
    """The depth of cut where the steady cut of the flat end mill ``shape`` over the
    tool-frame angles ``window`` (``lobes.immersion_window``) turns unstable
    (:func:`unstable` over ``n_rev`` revolutions), by bisection of [lo_mm, hi_mm]
    (``iters`` halvings; lo stable and hi unstable assumed). The map's s bins are the
    force model's ``ds_mm``: the depth is resolved to that bin (use 0.01 mm for a
    boundary of a few tenths of a millimetre; the simulation's 0.1 mm bins would round the
    depth to ±0.05 mm). ``start``: "static" (default) starts every cut from the static
    deflection under its mean force (:func:`static_modal_state`), so that only a small
    perturbation of the steady cut is left, which is what the linear lobes describe;
    "rest" starts at rest (the full load at once, a large entry transient)."""
    from robomill.cutting import lateral_window_map
    if start not in ("static", "rest"):
        raise ValueError(f"start {start!r} must be 'static' or 'rest'")
    lo, hi = float(lo_mm), float(hi_mm)
    for _ in range(int(iters)):
        a = 0.5 * (lo + hi)
        mat = lateral_window_map(shape, a, *window, ds_mm=fm.ds_mm)
        eta0 = None
        if start == "static":
            eta0 = static_modal_state(fm, mat, rpm, feed_mm_tooth, feed_dir, omega_rad_s, b)
        cut = steady_cut(fm, mat, rpm, feed_mm_tooth, feed_dir, omega_rad_s, zeta, b, n_rev,
                         chip=chip, eta0=eta0)
        if unstable(cut, axes):
            hi = a
        else:
            lo = a
    return 0.5 * (lo + hi)


def tool_frame_modes(participation_world: np.ndarray, world_R_tool: np.ndarray, *,
                     rotation: bool = False) -> np.ndarray:
    """Modal participation b (m, 6) of :func:`steady_cut` (tool axes) from the robot's
    TCP participation J_e Φ (6, m) in world axes: b[:, :3] = (J_e Φ)[:3]ᵀ R. ``rotation``
    keeps the TCP's rotation (the chip's Δθ × r); without it only the translation acts, as
    in the lobes (the translational 3 × 3 FRF)."""
    P = np.asarray(participation_world, dtype=np.float64)
    R = np.asarray(world_R_tool, dtype=np.float64)
    b = np.zeros((P.shape[1], 6))
    b[:, :3] = P[:3].T @ R
    if rotation:
        b[:, 3:] = P[3:].T @ R
    return b


def static_modal_state(fm: ForceModel, material: np.ndarray, rpm: float,
                       feed_mm_tooth: float, feed_dir, omega_rad_s, b) -> np.ndarray:
    """The modal coordinates of the static deflection under the mean force of the rigid
    cut (one revolution without feedback): η_i = b_i · F̄ / ω_i² (mass-normalised modes).
    A constant displacement leaves every chip as it is (u(t) - u(t - T) = 0), so the cut
    started there has the same mean force: it is the steady cut's static equilibrium."""
    om = np.atleast_1d(np.asarray(omega_rad_s, dtype=np.float64))
    bb = np.asarray(b, dtype=np.float64).reshape(len(om), 6)
    rigid = steady_cut(fm, material, rpm, feed_mm_tooth, feed_dir, om, np.full(len(om), 0.5),
                       bb, 1, chip="none")
    return (bb[:, :3] @ rigid.force.mean(axis=0)) / om ** 2


@dataclass(frozen=True)
class CutFrameModes:
    """The robot's elastic modes at a configuration, for :func:`steady_cut` in the cut
    frame (x = the feed, y = z × x, z = the tool axis, all in world axes in ``world_R_cut``
    's columns): ``omega_rad_s``, ``zeta`` (m,), ``b`` (m, 6) the modal participation of
    the TCP translation in cut axes (rotation left out, as in the lobes); ``modes`` the
    robot's :class:`robomill.robot.dynamics.ElasticModes`."""

    omega_rad_s: np.ndarray
    zeta: np.ndarray
    b: np.ndarray
    world_R_cut: np.ndarray
    modes: object

    def frf(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """The TCP's translational FRF (n, 3, 3) in cut axes, mm/N: E₃ᵀ H E₃."""
        H = self.modes.frf(frequencies_hz)
        R = self.world_R_cut
        return np.einsum("ji,fjk,kl->fil", R, H, R)


def cut_frame_modes(robot, q, feed_dir_world, tool_axis_world, zeta: float = 0.05
                    ) -> CutFrameModes:
    """:class:`CutFrameModes` of ``robot`` at the model angles ``q`` for a cut fed along
    ``feed_dir_world`` with the tool axis ``tool_axis_world`` (normal to the feed)."""
    from robomill.robot import elastic_modes
    z = np.asarray(tool_axis_world, dtype=np.float64)
    z = z / np.linalg.norm(z)
    x = np.asarray(feed_dir_world, dtype=np.float64)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    modes = elastic_modes(robot, q, zeta)
    om = np.ascontiguousarray(modes.omega_rad_s)
    return CutFrameModes(om, np.full(len(om), float(zeta)),
                         tool_frame_modes(modes.tcp_participation, R), R, modes)
