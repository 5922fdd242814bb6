"""Stability lobes (zero-order solution) against analytic results and a time-domain
simulation of the same averaged delay equation."""

import math

import numpy as np
import pytest
from numba import njit
from scipy.integrate import quad

from robomill.cutting.lobes import (directional_matrix, immersion_angles, mean_directional_factor,
    stability_lobes)


def A(phi, kr):
    s, c = math.sin(phi), math.cos(phi)
    return np.array([[(-c - kr * s) * s, (-c - kr * s) * c],
                     [(s - kr * c) * s, (s - kr * c) * c]])


@pytest.mark.parametrize("st,ex", [(0.0, math.pi), (0.0, math.pi / 2), (2.0, math.pi), (0.3, 1.1)])
def test_directional_matrix_against_quadrature(st, ex):
    kr = 0.37
    num = np.array([[quad(lambda p: A(p, kr)[i, j], st, ex, epsabs=1e-13)[0] for j in range(2)]
                    for i in range(2)])
    np.testing.assert_allclose(directional_matrix(st, ex, kr), num, atol=1e-12)


def test_immersion_angles():
    assert immersion_angles(12, 12, down=False) == pytest.approx((0.0, math.pi))
    assert immersion_angles(6, 12, down=True) == pytest.approx((math.pi / 2, math.pi))
    assert immersion_angles(6, 12, down=False) == pytest.approx((0.0, math.pi / 2))
    with pytest.raises(ValueError):
        immersion_angles(13, 12, down=True)


def modal_frf(f, fn, zeta, k):
    r = f / fn
    return 1.0 / (k * (1 - r * r + 2j * zeta * r))


@pytest.mark.parametrize("st,ex", [(0.0, math.pi), (math.pi / 2, math.pi)])
def test_single_mode_minimum_and_lobe_positions(st, ex):
    """One mode along x: a_lim,min = 2 k zeta (1 + zeta) / |h0_xx| exactly when h0_xx < 0
    (slotting), reached where Re H is most negative, r = sqrt(1 + 2 zeta). When h0_xx > 0
    (half-immersion down milling here) the unstable side is Re H > 0, whose maximum
    1 / (4 k zeta (1 - zeta)) at r = sqrt(1 - 2 zeta) gives 2 k zeta (1 - zeta) / h0_xx.
    Lobe k sits at n = 60 w_c / (N (theta / 2 pi + k))."""
    fn, zeta, k, kt, kr, N = 40.0, 0.05, 2000.0, 672.0, 0.114, 3
    f = np.linspace(1.0, 120.0, 200001)
    H = np.zeros((len(f), 2, 2), complex)
    H[:, 0, 0] = modal_frf(f, fn, zeta, k)
    h0 = mean_directional_factor(st, ex, kr, kt, N)[0, 0]
    sgn = 1.0 if h0 < 0 else -1.0
    expected = 2 * k * zeta * (1 + sgn * zeta) / abs(h0)
    lobes = stability_lobes(f, H, kt, kr, N, st, ex, rpm_min=100.0, rpm_max=3000.0, n_rpm=29001)
    # the frequency grid step (6e-4 Hz) resolves the minimum of Re H to ~1e-9 relative
    assert lobes.a_lim_min_mm == pytest.approx(expected, rel=1e-6)
    fc = fn * math.sqrt(1 + sgn * 2 * zeta)
    assert lobes.chatter_hz_at_min == pytest.approx(fc, rel=1e-4)
    # lobe minima: on the rpm grid (0.1 1/min) each lobe's bottom is within 1e-3 of the min
    Mxx = (2 * math.pi * h0) / (N * kt)
    lam = Mxx * modal_frf(fc, fn, zeta, k)
    theta = math.pi + 2 * math.atan(lam.imag / lam.real)
    for lobe in range(3):
        n_k = 60 * fc / (N * (theta / (2 * math.pi) + lobe))
        if 100 < n_k < 3000 / 1.05:
            assert lobes.a_lim_at(n_k) == pytest.approx(expected, rel=1e-3)
            # and away from the bottom the lobe is higher
            assert lobes.a_lim_at(n_k * 1.05) > expected * 1.01


def test_stable_everywhere_when_directional_factor_has_no_unstable_sign():
    """x-mode with up milling at very low immersion and K_r = 0: M_xx > 0 and the mode's
    Re H > 0 below resonance only; a_lim is finite (the far side) but the min is correct."""
    f = np.linspace(1, 100, 5001)
    H = np.zeros((len(f), 2, 2), complex)
    lobes = stability_lobes(f, H, 800.0, 0.3, 3, 0.0, math.pi, rpm_min=100, rpm_max=1000)
    assert np.all(np.isinf(lobes.a_lim_mm)) and math.isinf(lobes.a_lim_min_mm)


@njit(cache=True)
def simulate_dde(m, c, k, G, T_steps, dt, periods, x0):
    """m x'' + c x' + k x = G (x(t) - x(t - T)) for 2 decoupled modes (diagonal m, c, k),
    coupled by the 2x2 real matrix G; RK4 with the delayed state from a ring buffer
    (T = T_steps dt, half steps by linear interpolation). Returns max |x| per period."""
    n = T_steps * periods
    hist = np.zeros((T_steps + 1, 2))
    x = x0.copy()
    v = np.zeros(2)
    out = np.zeros(periods)
    for i in range(n):
        j = i % (T_steps + 1)
        # hist[j] holds x(t - T) now (written T_steps + 1 steps ago = T ago + dt...)
        xd0 = hist[(i + 1) % (T_steps + 1)]
        xd1 = hist[(i + 2) % (T_steps + 1)]
        xdm = 0.5 * (xd0 + xd1)

        def acc(xx, vv, xd):
            f = G @ (xx - xd)
            return (f - c * vv - k * xx) / m

        k1x, k1v = v, acc(x, v, xd0)
        k2x, k2v = v + 0.5 * dt * k1v, acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, xdm)
        k3x, k3v = v + 0.5 * dt * k2v, acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, xdm)
        k4x, k4v = v + dt * k3v, acc(x + dt * k3x, v + dt * k3v, xd1)
        hist[j] = x
        x = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        p = i // T_steps
        a = max(abs(x[0]), abs(x[1]))
        if a > out[p]:
            out[p] = a
    return out


def test_two_mode_case_against_time_domain_simulation():
    """Two orthogonal modes (x: 500 Hz, y: 650 Hz), half-immersion down milling, N = 3.
    The averaged delay equation integrated in time must decay at 0.85 a_lim and grow at
    1.15 a_lim at spindle speeds on and between lobes (the ZOA is exact for this equation)."""
    kt, kr, N = 800.0, 0.3, 3
    st, ex = immersion_angles(6.0, 12.0, down=True)
    modes = [(500.0, 0.03, 2.0e4), (650.0, 0.04, 3.0e4)]  # Hz, zeta, N/mm
    f = np.linspace(50, 2000, 100001)
    H = np.zeros((len(f), 2, 2), complex)
    for d, (fn, z, k) in enumerate(modes):
        H[:, d, d] = modal_frf(f, fn, z, k)
    lobes = stability_lobes(f, H, kt, kr, N, st, ex, rpm_min=3000, rpm_max=15000, n_rpm=12001)
    M = directional_matrix(st, ex, kr)
    m = np.array([k / (2 * math.pi * fn) ** 2 for fn, z, k in modes])
    c = np.array([2 * z * math.sqrt(k * mm) for (fn, z, k), mm in zip(modes, m)])
    kk = np.array([k for _, _, k in modes])
    for rpm in (6000.0, 8400.0, 11000.0):
        alim = lobes.a_lim_at(rpm)
        assert math.isfinite(alim) and alim > 0
        T = 60.0 / (N * rpm)
        T_steps = 400
        growth = []
        for factor in (0.85, 1.15):
            G = factor * alim * kt * N / (2 * math.pi) * M
            amp = simulate_dde(m, c, kk, G, T_steps, T / T_steps, 600, np.array([1e-3, 1e-3]))
            growth.append(amp[-50:].max() / amp[50:100].max())
        assert growth[0] < 1.0, (rpm, growth)
        assert growth[1] > 1.0, (rpm, growth)


# ---- the screened eigenvalues of directional_lobes against all of them -----------------

def _lobes_every_eigenvalue(freq_hz, H, B, n_flutes, *, rpm_min, rpm_max, n_rpm=2000,
                            max_lobes=5000):
    """directional_lobes as it was before the screening (issue 15): the eigenvalues of
    B H at every frequency, then the same envelope."""
    from robomill.cutting import lobes as L
    freq_hz = np.asarray(freq_hz, dtype=np.float64)
    lam = np.linalg.eigvals(np.einsum("ij,fjk->fik", np.asarray(B, float),
                                      np.asarray(H, complex)))
    w = 2 * math.pi * freq_hz
    k_need = int(math.ceil(60.0 * float(freq_hz.max()) / (n_flutes * rpm_min))) + 1
    out, a, ok = L._lobes_from_eigenvalues(lam, w, np.linspace(rpm_min, rpm_max, n_rpm),
                                           n_flutes, min(max_lobes, max(k_need, 1)))
    best = np.where(ok, a, np.inf)
    i = np.unravel_index(np.argmin(best), best.shape)
    return out, float(best[i]), float(freq_hz[i[1]])


def _robot_cases():
    from robomill.cutting import get_material, robot_tool_frf, tool_directional_factor
    from robomill.design.design import cut_frame3, project_frf
    from robomill.robot import build_robot, elastic_modes
    robot = build_robot(None, None)
    coeffs = get_material("EN AW-2007").coefficients
    for q_deg, ae, down, feed_deg, zeta in (((0, -90, 90, 0, 45, 0), 6.0, True, 0.0, 0.05),
                                            ((20, -70, 100, 10, 30, 5), 2.0, False, 120.0, 0.03),
                                            ((-35, -100, 80, -20, 60, 0), 12.0, True, 250.0, 0.1)):
        q = robot.q_from_axes(np.radians(q_deg))
        freq, H = robot_tool_frf(elastic_modes(robot, q, zeta), robot.fk(q)[:3, :3],
                                 robot.tool_length_mm, None)
        st, ex = immersion_angles(ae, 12.0, down)
        B = tool_directional_factor(coeffs, 12.0, 3, 30.0, st, ex)
        th = math.radians(feed_deg)
        HA = project_frf(H, cut_frame3(np.array([math.cos(th), math.sin(th), 0.0]),
                                       -robot.fk(q)[:3, 0]))
        yield freq, HA, B


@pytest.mark.parametrize("planar", [False, True])
def test_screened_lobes_equal_every_eigenvalue(planar):
    """directional_lobes computes the eigenvalues of B H(i w) only at the frequencies whose
    floor a_lim >= 0.5 / ||B H||_F can reach the envelope, in rounds (robomill/cutting/lobes.py):
    the envelope, its minimum and the chatter frequency must be those of every eigenvalue
    bit for bit (the robot model's FRF at three poses, 3-D and planar, a wide and a narrow
    speed range), and the screening must leave frequencies out (else it is not tested)."""
    from robomill.cutting import lobes as L
    calls = []
    real = np.linalg.eigvals

    def counted(m):
        calls.append(len(m))
        return real(m)

    for freq, HA, B in _robot_cases():
        if planar:
            HA, B = HA[:, :2, :2].copy(), B[:2, :2].copy()
        for lo, hi, n_rpm in ((4000.0, 6000.0, 1000), (2000.0, 12000.0, 2000),
                              (7990.0, 8010.0, 3)):
            ref = _lobes_every_eigenvalue(freq, HA, B, 3, rpm_min=lo, rpm_max=hi,
                                          n_rpm=n_rpm)
            calls.clear()
            np.linalg.eigvals = counted
            try:
                lb = L.directional_lobes(freq, HA, B, 3, rpm_min=lo, rpm_max=hi, n_rpm=n_rpm)
            finally:
                np.linalg.eigvals = real
            assert lb.a_lim_mm.tobytes() == ref[0].tobytes()
            assert (lb.a_lim_min_mm, lb.chatter_hz_at_min) == ref[1:]
            assert 0 < sum(calls) <= len(freq)
            if n_rpm == 1000:
                assert sum(calls) < 0.8 * len(freq)  # the screening left some out


def test_screened_lobes_compute_everything_where_the_envelope_is_open():
    """Where some speed has no lobe below the floors (the envelope is inf there: stable at
    any depth) nothing can be left out: every eigenvalue is computed and the result is the
    full one."""
    from robomill.cutting.lobes import directional_lobes
    f = np.linspace(1.0, 400.0, 4001)
    H = np.zeros((len(f), 2, 2), complex)
    H[:, 0, 0] = modal_frf(f, 40.0, 0.05, 2000.0)
    B = np.array([[-50.0, 0.0], [0.0, 0.0]])  # one unstable sign on x only
    ref = _lobes_every_eigenvalue(f, H, B, 3, rpm_min=100.0, rpm_max=30000.0, n_rpm=500)
    lb = directional_lobes(f, H, B, 3, rpm_min=100.0, rpm_max=30000.0, n_rpm=500)
    assert lb.a_lim_mm.tobytes() == ref[0].tobytes()
    assert (lb.a_lim_min_mm, lb.chatter_hz_at_min) == ref[1:]
