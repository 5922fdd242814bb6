"""Stability lobes of milling: Altintas and Budak's zero-order (averaged) solution.

Reference: Y. Altintas, E. Budak, "Analytical prediction of stability lobes in milling",
CIRP Annals 44(1), 1995, 357-362; Y. Altintas, *Manufacturing Automation*, 2nd ed., 2012,
ch. 3.

Frame (Altintas's): feed along +x, y = z_tool × x, z_tool = tool axis from tip to spindle;
the tool turns clockwise seen from the spindle (M03), a tooth's immersion angle phi is
measured clockwise from +y, so the front half of the tool is phi in [0, pi]. With feed +x
the material on the +y side is met first at phi = 0 (up milling, thin to thick), the
material on the -y side last (down milling / climb, thick to thin).

Model: the dynamic chip of a tooth at phi is h = (sin phi, cos phi)·(r(t) - r(t - T)),
r the tool's displacement relative to the workpiece; its force on the tool
F = K_t a h (-cos phi - K_r sin phi, sin phi - K_r cos phi). Averaged over the tooth
period: F = a K_t (N / 2 pi) M (r(t) - r(t - T)), M = ∫_{phi_st}^{phi_ex} A(phi) dphi, and with
r = H(i w) F the characteristic equation det(I - a K_t N/(2 pi) (1 - e^{-i w T}) M H) = 0.
For an eigenvalue lambda of M·H(i w) with Re lambda > 0 this gives exactly

    a_lim = pi / (N K_t Re lambda),   w T = pi + 2 atan(Im lambda / Re lambda) + 2 pi k,

spindle speed n = 60 / (N T) in 1/min (k = 0, 1, ... the lobe number). Altintas's form
a_lim = -2 pi Λ_R (1 + κ²) / (N K_t) with Λ = -1/(2 lambda) is the same.

Cutting coefficients: K_t (N/mm², tangential) and K_r (radial / tangential ratio). From the
material's eq. 10 coefficients (MODEL.md's signs: the force on the tool along n is k_nc·h,
negative, and along d is k_dc·h) the tangential coefficient is -k_nc and the radial -k_dc, so
K_r = k_dc / k_nc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


def immersion_angles(ae_mm: float, diameter_mm: float, down: bool) -> tuple[float, float]:
    """Entry and exit angles (rad, Altintas's phi) of a cut of radial depth ``ae_mm``."""
    if not 0 < ae_mm <= diameter_mm:
        raise ValueError(f"radial depth {ae_mm} mm must be in (0, D = {diameter_mm}]")
    w = math.acos(max(-1.0, 1.0 - 2.0 * ae_mm / diameter_mm))
    return (math.pi - w, math.pi) if down else (0.0, w)


def directional_matrix(phi_st: float, phi_ex: float, kr: float) -> np.ndarray:
    """M = ∫ A(phi) dphi over the immersion (closed form; see the module docstring)."""

    def prim(p: float) -> np.ndarray:
        s2, c2 = math.sin(2 * p), math.cos(2 * p)
        return np.array([
            [0.25 * c2 - kr * (0.5 * p - 0.25 * s2), -(0.5 * p + 0.25 * s2) + 0.25 * kr * c2],
            [(0.5 * p - 0.25 * s2) + 0.25 * kr * c2, -0.25 * c2 - kr * (0.5 * p + 0.25 * s2)],
        ])

    return prim(phi_ex) - prim(phi_st)


def mean_directional_factor(phi_st: float, phi_ex: float, kr: float, kt: float,
                            n_flutes: int) -> np.ndarray:
    """The averaged directional factor h0 = N K_t M / (2 pi) (N/mm² per mm of depth)."""
    return n_flutes * kt * directional_matrix(phi_st, phi_ex, kr) / (2 * math.pi)


@dataclass(frozen=True)
class Lobes:
    rpm: np.ndarray          # spindle speeds, 1/min
    a_lim_mm: np.ndarray     # critical axial depth at each speed (inf: stable at any depth)
    a_lim_min_mm: float      # the absolute minimum over all frequencies (speed-independent)
    chatter_hz_at_min: float
    method: str = "zero-order"   # or "semi-discretisation"

    def a_lim_at(self, rpm: float) -> float:
        return float(np.interp(rpm, self.rpm, self.a_lim_mm))


def stability_lobes(freq_hz: np.ndarray, H: np.ndarray, kt: float, kr: float,
                    n_flutes: int, phi_st: float, phi_ex: float, *, rpm_min: float,
                    rpm_max: float, n_rpm: int = 2000, max_lobes: int = 5000) -> Lobes:
    """Lobes from a 2×2 FRF ``H`` (F, 2, 2) in mm/N on ``freq_hz`` (F,), in Altintas's
    frame (x = feed). ``kt`` N/mm², ``kr`` ratio. Returns a_lim on an even rpm grid."""
    freq_hz = np.asarray(freq_hz, dtype=np.float64)
    H = np.asarray(H, dtype=np.complex128)
    if H.shape != (len(freq_hz), 2, 2):
        raise ValueError(f"H must be ({len(freq_hz)}, 2, 2), got {H.shape}")
    if kt <= 0:
        raise ValueError(f"tangential coefficient K_t = {kt} N/mm² must be > 0")
    B = mean_directional_factor(phi_st, phi_ex, kr, kt, n_flutes)
    return directional_lobes(freq_hz, H, B, n_flutes, rpm_min=rpm_min, rpm_max=rpm_max,
                             n_rpm=n_rpm, max_lobes=max_lobes)


def directional_lobes(freq_hz: np.ndarray, H: np.ndarray, B: np.ndarray, n_flutes: int, *,
                      rpm_min: float, rpm_max: float, n_rpm: int = 2000,
                      max_lobes: int = 5000) -> Lobes:
    """Zero-order lobes of any dimension: ``B`` (n, n) the mean directional factor per mm
    of depth (the tooth-period mean of dF/d(u(t) - u(t - T)), N/mm per mm, force on the
    tool per displacement of the tool), ``H`` (F, n, n) the tool's receptance in the same
    axes. With lambda an eigenvalue of B·H(i w), det(I - a (1 - e^{-i w T}) B H) = 0 gives
    a_lim = 1 / (2 Re lambda) (Re lambda > 0) and w T = pi + 2 atan(Im lambda / Re lambda)
    + 2 pi k (the 2-D case: B = N K_t M / (2 pi), see the module docstring)."""
    freq_hz = np.asarray(freq_hz, dtype=np.float64)
    H = np.asarray(H, dtype=np.complex128)
    B = np.asarray(B, dtype=np.float64)
    n = B.shape[0]
    if B.shape != (n, n) or H.shape != (len(freq_hz), n, n):
        raise ValueError(f"B must be (n, n) and H (F, n, n); got {B.shape}, {H.shape}")
    if not (0 < rpm_min < rpm_max):
        raise ValueError("need 0 < rpm_min < rpm_max")
    M = np.einsum("ij,fjk->fik", B, H)  # (F, n, n)
    w = 2 * math.pi * freq_hz
    rpm_grid = np.linspace(rpm_min, rpm_max, n_rpm)
    # lobe k reaches n = 60 f / (N (theta / 2 pi + k)) < 60 f / (N k): beyond
    # k = 60 f_max / (N rpm_min) no lobe reaches the speed range
    k_need = int(math.ceil(60.0 * float(freq_hz.max()) / (n_flutes * rpm_min))) + 1
    n_lobes = min(max_lobes, max(k_need, 1))
    F = M.shape[0]
    # every eigenvalue's real part is at most ||M||_F, so a_lim >= 0.5 / ||M||_F at each
    # frequency (a floor, with a margin far beyond LAPACK's backward error)
    fro = np.sqrt(np.sum(M.real ** 2 + M.imag ** 2, axis=(1, 2))) * (1.0 + SCREEN_MARGIN)
    with np.errstate(divide="ignore"):
        a_floor = np.where(fro > 0, 0.5 / fro, np.inf)
    lam = np.full((F, n), -1.0 + 0.0j)  # not computed: no positive real part, no lobe
    done = np.zeros(F, dtype=bool)
    # the frequencies in rising order of their floor (the resonances first), in growing
    # shares, until the envelope lies below the floor of everything left out
    shares = SCREEN_SHARES if F > SCREEN_MIN_FREQUENCIES else (1.0,)
    for share in shares:
        k_th = int(share * (F - 1))
        want = (a_floor <= np.partition(a_floor, k_th)[k_th]) if share < 1.0 else \
            np.ones(F, dtype=bool)
        want = _with_neighbours(want) & ~done
        if want.any():
            lam[want] = np.linalg.eigvals(M[want])
            done |= want
        out, a, ok_branch = _lobes_from_eigenvalues(lam, w, rpm_grid, n_flutes, n_lobes)
        if done.all():
            break
        # a curve segment left out has an end not computed: both its ends are among
        # those frequencies and their neighbours, where a_lim >= tau; below tau (with
        # the slack for the interpolation's rounding) the envelope is exact
        tau = float(np.min(a_floor[_with_neighbours(~done)]))
        if np.all(out < tau * (1.0 - SCREEN_SLACK)):
            break
    best = np.where(ok_branch, a, np.inf)
    i_min = np.unravel_index(np.argmin(best), best.shape)
    return Lobes(rpm_grid, out, float(best[i_min]), float(freq_hz[i_min[1]]))


SCREEN_MARGIN = 1e-9
"""Relative margin on the Frobenius norm as the bound of every eigenvalue's real part
(:func:`directional_lobes`): LAPACK's eigenvalues are exact for a matrix within ~1e-15
||M|| of M, and the norm's own rounding is ~1e-16."""
SCREEN_SLACK = 1e-6
"""The envelope must lie this fraction below the floor of every frequency left out."""
SCREEN_SHARES = (0.45, 0.55, 0.7, 0.85, 1.0)
"""The growing shares of the frequencies (those of the lowest floor first) whose
eigenvalues are computed before each check (a check costs a rasterisation of the lobes,
about 7 % of the eigenvalues of all frequencies; on the samples 45-70 % are needed)."""
SCREEN_MIN_FREQUENCIES = 256
"""Below this many frequencies every eigenvalue is computed at once."""


def _with_neighbours(mask: np.ndarray) -> np.ndarray:
    """``mask`` with each True's neighbours set (a curve segment joins neighbours)."""
    m = mask.copy()
    m[1:] |= mask[:-1]
    m[:-1] |= mask[1:]
    return m


def _lobes_from_eigenvalues(lam: np.ndarray, w: np.ndarray, rpm_grid: np.ndarray,
                            n_flutes: int, n_lobes: int
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The lower envelope of the lobes on ``rpm_grid`` from the eigenvalues ``lam`` (F, n)
    of B H(i w): (envelope, a_lim (n, F), branch has Re lambda > 0 (n, F))."""
    lam = np.sort_complex(lam)  # a stable order; jumps between branches are cut below
    lr, li = lam.real.T, lam.imag.T  # (n, F)
    ok_branch = lr > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(ok_branch, 0.5 / np.where(ok_branch, lr, 1.0), np.inf)
        theta = math.pi + 2.0 * np.arctan2(li, np.where(lr > 0, lr, 1.0))
    # a jump of theta between neighbouring samples is a change of branch, not a curve
    jump = np.zeros_like(ok_branch)
    jump[:, 1:] = np.abs(np.diff(theta, axis=1)) > 1.0
    out = np.full(rpm_grid.shape[0], np.inf)
    ab = np.ascontiguousarray(a)
    seg_ok = np.ascontiguousarray(ok_branch[:, :-1] & ok_branch[:, 1:] & ~jump[:, 1:])
    with np.errstate(divide="ignore"):
        for k in range(n_lobes):  # one lobe at a time: memory O(F), not O(F K)
            T = (theta + 2 * math.pi * k) / w[None, :]  # (2, F)
            n_branch = np.ascontiguousarray(60.0 / (n_flutes * T))
            _rasterise_segments(rpm_grid, n_branch, ab, seg_ok, out)
    return out, a, ok_branch


@njit(cache=True)
def _rasterise_segments(rpm_grid, n_branch, a_branch, seg_ok, out):
    """Lower envelope over the curve segments (n_branch[b, i..i+1], a_branch[b, i..i+1])
    sampled at the even grid ``rpm_grid``, into ``out`` (initialised to inf)."""
    nb, nf = n_branch.shape
    g = rpm_grid.shape[0]
    lo_g, hi_g = rpm_grid[0], rpm_grid[g - 1]
    step = (hi_g - lo_g) / (g - 1)
    for b in range(nb):
        for i in range(nf - 1):
            if not seg_ok[b, i]:
                continue
            n0, n1 = n_branch[b, i], n_branch[b, i + 1]
            a0, a1 = a_branch[b, i], a_branch[b, i + 1]
            lo, hi = min(n0, n1), max(n0, n1)
            if hi < lo_g or lo > hi_g:
                continue
            j0 = max(0, int(math.ceil((lo - lo_g) / step)))
            j1 = min(g - 1, int(math.floor((hi - lo_g) / step)))
            for j in range(j0, j1 + 1):
                n = rpm_grid[j]
                t = 0.0 if hi == lo else (n - n0) / (n1 - n0)
                a = a0 + t * (a1 - a0)
                if a < out[j]:
                    out[j] = a


# ---- the directional factor of the flute-segment force model ---------------------------

def lateral_window_map(shape, ap_mm: float, theta_lo_rad: float, theta_hi_rad: float, *,
                       ds_mm: float = 0.1, n_angle: int = 360) -> np.ndarray:
    """Engagement map (robomill/stock/engagement.py's layout) of a flat end mill's lateral
    face from z = 0 to ``ap_mm`` on the tool-frame angles [theta_lo, theta_hi)
    (counterclockwise from +x about the tool axis; may wrap past 2 pi)."""
    n_s = int(math.ceil(shape.s_max / ds_mm)) + 1
    m = np.zeros((n_angle, n_s), dtype=bool)
    j0 = int(round(shape.s_corner_end / ds_mm))
    j1 = min(int(round((shape.s_corner_end + ap_mm) / ds_mm)), n_s)
    a = (np.arange(n_angle) + 0.5) * (2 * math.pi / n_angle)
    rows = np.mod(a - theta_lo_rad, 2 * math.pi) < (theta_hi_rad - theta_lo_rad)
    m[np.ix_(rows, np.arange(j0, j1))] = True
    return m


def immersion_window(phi_st: float, phi_ex: float) -> tuple[float, float]:
    """Altintas's immersion (phi clockwise from +y, feed +x) as the tool-frame angle window
    [theta_lo, theta_hi) of a feed along +x_tool: theta = pi/2 - phi."""
    return 0.5 * math.pi - phi_ex, 0.5 * math.pi - phi_st


def segment_engagement(model, material: np.ndarray, feed_dir=(1.0, 0.0, 0.0), *,
                       feed_mm_tooth: float = 0.1):
    """The linearised segment model's pieces for :func:`segment_directional_factor` and
    its relatives: returns (cvec (S, 3): db (t k_tc + d k_dc + n k_nc) per segment, d0
    (S, 3): the segments' d at φ = 0, their map column j (S,), and a function of the spindle
    angle φ giving (Rz(-φ), the engaged mask (S,)): on material of ``material`` with a
    static chip (feed per tooth along ``feed_dir``, tool axes) above h_min)."""
    seg = model.segments
    c = model.coefficients
    mat = np.asarray(material, dtype=bool)
    n_angle, n_s = mat.shape
    theta = np.asarray(seg.theta, dtype=np.float64)
    j = np.floor(np.asarray(seg.s) / model.ds_mm).astype(np.int64)
    on_map = (j >= 0) & (j < n_s)
    j = np.clip(j, 0, n_s - 1)
    d0 = np.asarray(seg.d, dtype=np.float64)
    cvec = (np.asarray(seg.t) * c.k_tc + d0 * c.k_dc + np.asarray(seg.n) * c.k_nc) \
        * np.asarray(seg.db, dtype=np.float64)[:, None]
    v = np.asarray(feed_dir, dtype=np.float64)
    v = feed_mm_tooth * v / np.linalg.norm(v)

    def at(p: float):
        k = np.minimum((np.mod(theta - p, 2 * math.pi) * (n_angle / (2 * math.pi)))
                       .astype(np.int64), n_angle - 1)
        co, si = math.cos(p), math.sin(p)
        Rm = np.array([[co, si, 0.0], [-si, co, 0.0], [0.0, 0.0, 1.0]])  # Rz(-phi)
        h = d0 @ (Rm.T @ v)  # d(phi) . v = d0 . Rz(phi) v
        return Rm, on_map & mat[k, j] & (h > model.h_min_mm)

    return cvec, d0, j, at


def segment_directional_factor(model, material: np.ndarray, feed_dir=(1.0, 0.0, 0.0), *,
                               feed_mm_tooth: float = 0.1, n_phi: int | None = None
                               ) -> np.ndarray:
    """The mean over a revolution of dF/dΔ, the linearisation of the flute-segment force
    model (eq. 10, a :class:`robomill.cutting.forces.ForceModel`) about its static chip on
    the engagement map ``material``: a segment i on material whose static chip (feed per
    tooth along ``feed_dir``, tool axes) exceeds h_min adds
    db_i (t_i k_tc + d_i k_dc + n_i k_nc) d_iᵀ, its vectors at the spindle angle (the
    simulation's regenerative chip h_i = h_static + d_i · Δ, Δ = u(t) - u(t - T)).
    Returns B (3, 3), N/mm, tool axes, force on the tool per displacement of the tool:
    the zero-order lobes' B per mm of depth is this divided by the depth of the map
    (exact for the cylindrical face: every segment sweeps every angle). Midpoint rule for
    the engagement, ``n_phi`` spindle angles (default 4 per map bin)."""
    n_phi = 4 * np.asarray(material).shape[0] if n_phi is None else int(n_phi)
    cvec, d0, _, at = segment_engagement(model, material, feed_dir,
                                         feed_mm_tooth=feed_mm_tooth)
    B = np.zeros((3, 3))
    for p in (np.arange(n_phi) + 0.5) * (2 * math.pi / n_phi):
        Rm, eng = at(p)
        B += Rm @ (cvec[eng].T @ d0[eng]) @ Rm.T
    return B / n_phi


# ---- the frequency grid of an FRF built from modes ---------------------------------------

def frf_grid(frequencies_hz, damping_ratios, *, low_fraction: float = 0.1,
             high_factor: float = 3.0, n_log: int = 4000, band_halfwidths: float = 4.0,
             band_points: int = 401, skirt_halfwidths: float = 20.0,
             skirt_points: int = 201) -> np.ndarray:
    """The frequencies (Hz, sorted, unique) at which the lobes sample an FRF made of modes
    (``robomill lobes`` and ``design`` alike): a log-spaced grid from ``low_fraction`` of
    the lowest mode to ``high_factor`` times the highest, plus, around every mode f_n with
    damping ζ, ``band_points`` across f_n (1 ± ``band_halfwidths`` ζ) (401 points over
    ±4 ζ: 50 per half-power band 2 ζ f_n, which puts the extremum of Re H within 1e-4 of
    its value) and ``skirt_points`` over f_n (1 ± ``skirt_halfwidths`` ζ). No mode is
    missed whatever the ratio of the highest to the lowest frequency."""
    f = np.asarray(frequencies_hz, dtype=np.float64).ravel()
    z = np.broadcast_to(np.asarray(damping_ratios, dtype=np.float64), f.shape)
    if len(f) == 0 or not np.all((f > 0) & np.isfinite(f)):
        raise ValueError("modal frequencies must be positive and finite")
    if not np.all((z >= 0) & (z < 1)):
        raise ValueError("damping ratios must be in [0, 1)")
    lo, hi = low_fraction * float(f.min()), high_factor * float(f.max())
    parts = [np.geomspace(lo, hi, n_log)]
    zz = np.maximum(z, 1e-4)  # an undamped mode still gets a band
    for fn, zn in zip(f, zz):
        parts.append(fn * (1.0 + zn * np.linspace(-band_halfwidths, band_halfwidths,
                                                  band_points)))
        parts.append(fn * (1.0 + zn * np.linspace(-skirt_halfwidths, skirt_halfwidths,
                                                  skirt_points)))
    g = np.concatenate(parts)
    return np.unique(g[(g >= lo) & (g <= hi)])


def tool_directional_factor(coefficients, diameter_mm: float, flutes: int, helix_deg: float,
                            phi_st: float, phi_ex: float, *, hand: int = 1,
                            axial: bool = True) -> np.ndarray:
    """B per mm of depth (3, 3; cut frame: x = feed, y = z_tool × x, z = tool axis) of a
    flat end mill's lateral face in the immersion (phi_st, phi_ex) (Altintas's angles), from
    the flute-segment model (:func:`segment_directional_factor`, the simulation's own
    segments and eq. 10 coefficients). ``axial=False`` keeps the in-plane block only
    (the z row and column zero: the planar lobes)."""
    from .flutes import flute_segments
    from .forces import ForceModel
    from .toolshape import ToolShape

    a_ref = 0.5 * diameter_mm
    shape = ToolShape(float(diameter_mm), 0.0, a_ref + 2.0)
    model = ForceModel(flute_segments(shape, int(flutes), float(helix_deg), hand=hand),
                       coefficients)
    mat = lateral_window_map(shape, a_ref, *immersion_window(phi_st, phi_ex),
                             ds_mm=model.ds_mm)
    B = segment_directional_factor(model, mat) / a_ref
    if not axial:
        B[2, :] = 0.0
        B[:, 2] = 0.0
    return B


# ---- semi-discretisation: the lobes the averaging misses (flip lobes) --------------------

def segment_directional_series(model, material: np.ndarray, angles_rad, feed_dir=(1.0, 0.0, 0.0),
                               *, feed_mm_tooth: float = 0.1) -> np.ndarray:
    """dF/dΔ of the flute-segment model at each spindle angle of ``angles_rad`` (the
    instantaneous directional matrix, (len, 3, 3), N/mm, tool axes; its mean over a
    revolution is :func:`segment_directional_factor`)."""
    cvec, d0, _, at = segment_engagement(model, material, feed_dir,
                                         feed_mm_tooth=feed_mm_tooth)
    out = np.zeros((len(angles_rad), 3, 3))
    for i, p in enumerate(np.asarray(angles_rad, dtype=np.float64)):
        Rm, eng = at(p)
        out[i] = Rm @ (cvec[eng].T @ d0[eng]) @ Rm.T
    return out


def semidiscrete_step_matrices(B_steps: np.ndarray, omega: np.ndarray, zeta: np.ndarray,
                               Phi: np.ndarray, a_mm: float, h: float):
    """Zeroth-order semi-discretisation (T. Insperger, G. Stépán, Int. J. Numer. Meth. Engng
    55, 2002, 503-518; the updated form: Int. J. Numer. Meth. Engng 61, 2004, 117-141) of
    η̈ + 2ζω η̇ + ω² η = Φᵀ a B(t) Φ (η(t) - η(t - τ)) over k = len(B_steps) steps of h:
    on step i, y = [η, η̇]: y_{i+1} = P_i y_i + Q_i η_del, η_del the mean of the two delayed
    samples, P_i, Q_i from one matrix exponential of the augmented system."""
    import scipy.linalg
    m = len(omega)
    A0 = np.zeros((2 * m, 2 * m))
    A0[:m, m:] = np.eye(m)
    A0[m:, :m] = -np.diag(omega ** 2)
    A0[m:, m:] = -np.diag(2 * zeta * omega)
    out = []
    for B in B_steps:
        L = a_mm * (Phi.T @ B @ Phi)
        Aug = np.zeros((3 * m, 3 * m))
        Aug[:2 * m, :2 * m] = A0
        Aug[m:2 * m, :m] += L
        Aug[m:2 * m, 2 * m:] = -L
        E = scipy.linalg.expm(Aug * h)
        out.append((E[:2 * m, :2 * m], E[:2 * m, 2 * m:]))
    return out


def semidiscrete_spectral_radius(B_steps: np.ndarray, omega, zeta, Phi, a_mm: float,
                                 tooth_period_s: float) -> float:
    """The spectral radius of the monodromy matrix over one tooth period (< 1: stable) of
    the semi-discretised delay equation (see :func:`semidiscrete_step_matrices`); the
    state holds y_i and the k delayed η, dimension (2 + k) m."""
    omega = np.asarray(omega, dtype=np.float64)
    zeta = np.broadcast_to(np.asarray(zeta, dtype=np.float64), omega.shape)
    Phi = np.asarray(Phi, dtype=np.float64).reshape(3, len(omega))
    k = len(B_steps)
    m = len(omega)
    h = tooth_period_s / k
    mats = semidiscrete_step_matrices(np.asarray(B_steps), omega, zeta, Phi, a_mm, h)
    n = (2 + k) * m
    Mon = np.eye(n)
    for P, Q in mats:
        D = np.zeros((n, n))
        D[:2 * m, :2 * m] = P
        # delayed η_(i-k+1) and η_(i-k): slots k-1 and k of the history (slot s holds η_(i-s))
        s1 = 2 * m + (k - 2) * m
        s2 = 2 * m + (k - 1) * m
        D[:2 * m, s1:s1 + m] += 0.5 * Q
        D[:2 * m, s2:s2 + m] += 0.5 * Q
        D[2 * m:3 * m, :m] = np.eye(m)           # slot 1 <- η_i
        D[3 * m:, 2 * m:n - m] = np.eye((k - 1) * m)  # slot s+1 <- slot s
        Mon = D @ Mon
    return float(np.abs(np.linalg.eigvals(Mon)).max())


def semidiscrete_boundary(model, material_per_mm: np.ndarray, a_ref_mm: float, rpm: float,
                          omega, zeta, Phi, *, feed_dir=(1.0, 0.0, 0.0), k: int = 40,
                          sub: int = 4, a_lo: float = 0.01, a_hi: float = 50.0,
                          n_scan: int = 40, iters: int = 12) -> float:
    """The reference implementation (Insperger's full state on even steps; B scaled
    from one depth, exact for straight flutes only): ``robomill lobes`` and ``design`` use
    :mod:`robomill.cutting.semidiscrete`. The critical depth at ``rpm`` by
    semi-discretisation: B(t) over one tooth period from
    the segment model on ``material_per_mm`` (an engagement map ``a_ref_mm`` deep; B scales
    with the depth), ``k`` steps of ``sub`` angles each; the smallest depth on a geometric
    scan from ``a_lo`` to ``a_hi`` where the spectral radius reaches 1, refined by bisection
    (inf: stable up to ``a_hi``)."""
    z = model.n_flutes
    tau = 60.0 / (rpm * z)
    pitch = 2 * math.pi / z
    # the spindle turns clockwise: phi grows with time (the kernel's convention)
    ang = (np.arange(k * sub) + 0.5) * pitch / (k * sub)
    Bs = segment_directional_series(model, material_per_mm, ang, feed_dir) / a_ref_mm
    B_steps = Bs.reshape(k, sub, 3, 3).mean(axis=1)
    rho = lambda a: semidiscrete_spectral_radius(B_steps, omega, zeta, Phi, a, tau)  # noqa: E731
    grid = np.geomspace(a_lo, a_hi, n_scan)
    prev = a_lo
    for a in grid:
        if rho(a) >= 1.0:
            lo, hi = prev, a
            for _ in range(iters):
                mid = 0.5 * (lo + hi)
                if rho(mid) >= 1.0:
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        prev = a
    return math.inf
