"""The chip against the surface the earlier teeth left (surface memory, issue 16): the
kernel's recursion c(t) = c1(t) + min(0, c(t - T)) against a slow obvious loop that keeps
the whole displacement history and takes, at every flute node, the explicit minimum over
all earlier teeth k of k h_feed + d . (u(t) - u(t - k T)); a cut where the tool leaves
the material for whole teeth, so that the chip must come from two or more teeth back;
and the smallest case that diverges with the chip against the previous tooth only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from naive_forces import naive_forces, node_chips
from robomill.cutting.flutes import flute_segments
from robomill.cutting.forces import ForceModel
from robomill.cutting.lobes import immersion_window, lateral_window_map
from robomill.cutting.materials import get_material
from robomill.cutting.toolshape import ToolShape
from robomill.simulate.chatter import steady_cut
from robomill.simulate.simulation import zoh_transition

TABLE3 = get_material().coefficients
SLOT = immersion_window(0.0, math.pi)


def _mode(axis, fn_hz, k_n_mm):
    w = 2 * math.pi * fn_hz
    b = np.zeros((1, 6))
    b[0, axis] = 1.0 / math.sqrt(k_n_mm / w ** 2)  # mass-normalised: static compliance 1/k
    return w, b


def _slow_memory_loop(fm, mat, rpm, fz, w, zeta, b, n_steps, eta0, memory=True,
                      h_max=math.inf):
    """The obvious loop: u of every step kept (u before the start = u(0)); at every step
    each node's chip is min over k = 1 .. floor(t / T) + 1 of the chip of eq. 9 with the
    velocity k v_feed + (u(t) - u(t - kT)) / dt_chip (memory=False: k = 1 only), the forces
    from the naive twin of the force kernel with those chips, the mode stepped exactly
    (ZOH). Returns (u_y or u_x series, force series, count of node chips whose minimum
    came from k >= 2). ``h_max``: the force's chips capped there (the memory keeps the
    chips themselves)."""
    seg = fm.segments
    z = seg.n_flutes
    spr = fm.steps_per_rev
    n_rev_s = rpm / 60.0
    dt_chip = 1.0 / (n_rev_s * z)
    dt = 1.0 / (n_rev_s * spr)
    T = spr // z
    A, g = zoh_transition(np.array([w]), np.array([zeta]), dt)
    axis = int(np.flatnonzero(b[0])[0])
    v_feed = np.array([fz / dt_chip, 0.0, 0.0])
    eta, deta = float(eta0), 0.0
    hist = []
    u_out, f_out = [], []
    n_deep = 0
    phi = 0.0
    c = TABLE3
    coeffs = (c.k_te, c.k_tc, c.k_de, c.k_dc, c.k_ne, c.k_nc)
    for t in range(n_steps):
        u_now = np.zeros(3)
        u_now[axis] = b[0, axis] * eta
        hist.append(u_now)
        best = None
        k_max = t // T + 1 if memory else 1
        for k in range(1, k_max + 1):
            u_old = hist[max(t - k * T, 0)]
            ch = node_chips(seg, k * v_feed + (u_now - u_old) / dt_chip, np.zeros(3), phi,
                            dt_chip)
            if best is None:
                best = [x.copy() for x in ch]
                arg = [np.ones(len(x), int) for x in ch]
            else:
                for i in range(3):
                    lower = ch[i] < best[i]
                    best[i] = np.where(lower, ch[i], best[i])
                    arg[i] = np.where(lower, k, arg[i])
        _, F, _, _, phi_next, _ = naive_forces(seg, coeffs, mat, np.zeros(3), np.zeros(3),
                                               n_rev_s, phi, 1, steps_per_rev=spr,
                                               chips=tuple(np.minimum(x, h_max) for x in best))
        # nodes that cut (chip > 0) with the minimum from two or more teeth back
        n_deep += int(np.sum((arg[1] >= 2) & (best[1] > 0.0)))
        q = b[0, axis] * F[0, axis]
        eta, deta = (A[0, 0, 0] * eta + A[0, 0, 1] * deta + g[0, 0] * q,
                     A[0, 1, 0] * eta + A[0, 1, 1] * deta + g[0, 1] * q)
        u_out.append(b[0, axis] * eta)
        f_out.append(F[0])
        phi = phi_next
    return np.array(u_out), np.array(f_out), n_deep


def _leaving_the_cut():
    """The 3 mm slot with a 40 Hz mode along the feed started 0.5 mm back (below): the
    force model, map, mode, initial modal state and 2 revolutions of steps."""
    shape = ToolShape(12.0, 0.0, 8.0)
    fm = ForceModel(flute_segments(shape, 3, 45.0), TABLE3)
    mat = lateral_window_map(shape, 3.0, *SLOT)
    w, b = _mode(0, 40.0, 1.0e3)
    return fm, mat, w, b, -0.5 / b[0, 0], 2 * 360


def test_surface_memory_against_the_slow_loop_when_the_tool_leaves_the_cut():
    """A 12 mm 3-flute 45 deg end mill in a 3 mm slot at 3000 1/min (tooth frequency
    150 Hz), f_z = 0.08 mm, with a 40 Hz mode along the feed x (1e3 N/mm, 2 %) started
    0.5 mm back: the tool swings along x by more than a feed per tooth in one tooth period,
    so whole teeth pass through the air (no force for a tooth period or more: measured
    91 windows of 120 steps) and the tooth after
    them cuts the surface of a tooth two or more periods back. The kernel (the recursion
    over one tooth period) against the slow loop (the explicit minimum over all earlier
    teeth), 2 revolutions: the same displacement to 1e-9 of its peak (the two differ only
    in the order of sums; integer delay, 120 steps); the minimum came from k >= 2 at many
    node chips (measured 20 520; asserted > 100); the chip against the previous tooth only
    (one-period) gives a different motion (by more than 1 % of the peak)."""
    fm, mat, w, b, eta0, n = _leaving_the_cut()
    fast = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 2,
                      eta0=[eta0])
    one = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 2,
                     chip="one-period", eta0=[eta0])
    u_slow, f_slow, n_deep = _slow_memory_loop(fm, mat, 3000.0, 0.08, w, 0.02, b, n, eta0)
    peak = np.abs(u_slow).max()
    np.testing.assert_allclose(fast.u[:, 0], u_slow, rtol=0, atol=1e-9 * peak)
    np.testing.assert_allclose(fast.force, f_slow, rtol=0,
                               atol=1e-9 * np.abs(f_slow).max())
    assert n_deep > 100
    # whole teeth without force: a tooth period (120 steps) with |F| = 0
    fmag = np.linalg.norm(fast.force, axis=1)
    idle = np.convolve((fmag == 0.0).astype(int), np.ones(120, int), mode="valid")
    assert idle.max() == 120
    assert np.abs(one.u[:, 0] - fast.u[:, 0]).max() > 0.01 * peak


def test_the_chip_cap_against_the_slow_loop():
    """The chip cap (the simulation's: the cutter's radius, which bounds a runaway
    vibration) applied at 0.05 mm, below most chips of this cut (f_z 0.08 mm), so that it
    acts: the kernel against the slow loop with the force's chips capped at 0.05 mm and
    the memory kept uncapped, 2 revolutions, the same displacement and force to 1e-9 of
    their peaks; the kernel counts the capped segments (> 1000) and the motion differs
    from the uncapped one by more than 1 %. At the default cap (the 6 mm radius) nothing
    of this cut is capped."""
    fm, mat, w, b, eta0, n = _leaving_the_cut()
    capped = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 2,
                        eta0=[eta0], h_max_mm=0.05)
    free = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 2, eta0=[eta0])
    u_slow, f_slow, _ = _slow_memory_loop(fm, mat, 3000.0, 0.08, w, 0.02, b, n, eta0,
                                          h_max=0.05)
    np.testing.assert_allclose(capped.u[:, 0], u_slow, rtol=0,
                               atol=1e-9 * np.abs(u_slow).max())
    np.testing.assert_allclose(capped.force, f_slow, rtol=0,
                               atol=1e-9 * np.abs(f_slow).max())
    assert capped.capped > 1000 and free.capped == 0
    assert np.abs(capped.u[:, 0] - free.u[:, 0]).max() > 0.01 * np.abs(free.u[:, 0]).max()


def test_one_period_option_equals_its_slow_loop():
    """The one-period chip (kept for comparison) against the same slow loop limited to
    k = 1, in the case above: 1e-9 of the peak displacement."""
    shape = ToolShape(12.0, 0.0, 8.0)
    fm = ForceModel(flute_segments(shape, 3, 45.0), TABLE3)
    mat = lateral_window_map(shape, 3.0, *SLOT)
    w, b = _mode(0, 40.0, 1.0e3)
    eta0 = -0.3 / b[0, 0]
    one = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 1,
                     chip="one-period", eta0=[eta0])
    u_slow, _, _ = _slow_memory_loop(fm, mat, 3000.0, 0.08, w, 0.02, b, 360, eta0,
                                     memory=False)
    np.testing.assert_allclose(one.u[:, 0], u_slow, rtol=0,
                               atol=1e-9 * np.abs(u_slow).max())


def test_the_smallest_diverging_case_stays_bounded():
    """One mode along y (250 Hz, 2 %, 1e4 N/mm), a 10 mm slot at 3000 1/min with Table 3's
    coefficients, started at rest: with the chip against the previous tooth only the
    vibration runs past the tool's radius within 50 revolutions (measured 11.3 mm; at
    9 mm it is 2.7 mm and still growing, at 20 mm 2e9 mm): every chip after a tooth in
    the air is taken from a surface that was never cut. With the surface memory it
    settles in a limit cycle of 0.19 mm (revolutions 40-50 equal to 20-30 within 1 %;
    asserted 5 %), forces of the size of the cut (peak 960 N; asserted < 2000 N)."""
    shape = ToolShape(12.0, 0.0, 30.0)
    fm = ForceModel(flute_segments(shape, 3, 45.0), TABLE3)
    w, b = _mode(1, 250.0, 1.0e4)
    mat = lateral_window_map(shape, 10.0, *SLOT)
    one = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 50,
                     chip="one-period")
    assert np.abs(one.u[:, 1]).max() > 6.0
    mem = steady_cut(fm, mat, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 50)
    assert np.all(np.isfinite(mem.u)) and np.all(np.isfinite(mem.force))
    late = np.abs(mem.u[40 * 360:, 1]).max()
    mid = np.abs(mem.u[20 * 360:30 * 360, 1]).max()
    assert abs(late / mid - 1.0) < 0.05 and late < 0.5
    assert np.linalg.norm(mem.force, axis=1).max() < 2000.0


# --- the simulation against the lobes at the robot's pose ------------------------------

def _stairway_pose_case(edge=False):
    """The robot's 24 elastic modes (5 % damping) at the stairway's deepest step: tool
    down at (1380, 45, 520) mm in the world (benchmarks/bench_simulate.py's placement,
    slot 1 at y = 97.5 mm of the workpiece), the configuration with the largest joint-limit
    margin, feed along +Y0 (the slots'). The cut frame: x = feed, y = z × x, z = the tool
    axis (+Z0); the modes' TCP translation turned into it (the lobes' 3 × 3 FRF: the TCP
    rotation is left out of both). 12 mm 3-flute 45 deg end mill, slot, Table 3's cutting
    terms (edge terms off: the lobes linearise the cutting terms)."""
    from robomill.cutting import frf_grid, segment_directional_factor
    from robomill.robot import build_robot, solve_ik, tool_pose
    from robomill.simulate.chatter import cut_frame_modes
    robot = build_robot()
    p = np.array([1350.0 + 30.0, -52.5 + 97.5, 500.0 + 20.0])
    sol = max(solve_ik(robot, tool_pose(p, np.array([0.0, 0.0, 1.0]))).solutions,
              key=lambda s: s.min_limit_margin_rad)
    cm = cut_frame_modes(robot, sol.q, (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), 0.05)
    shape = ToolShape(12.0, 0.0, 30.0)
    c = TABLE3 if edge else dataclasses.replace(TABLE3, k_te=0.0, k_de=0.0, k_ne=0.0)
    segs = flute_segments(shape, 3, 45.0)
    B = segment_directional_factor(ForceModel(segs, c),
                                   lateral_window_map(shape, 5.0, *SLOT)) / 5.0
    om, ze, b = cm.omega_rad_s, cm.zeta, cm.b
    freq = frf_grid(cm.modes.frequencies_hz, ze)
    H = cm.frf(freq)
    return ForceModel(segs, c, ds_mm=0.01), shape, om, ze, b, freq, H, B


def _robot_pose_agreement(rpm):
    from robomill.cutting import directional_lobes
    from robomill.simulate.chatter import simulated_boundary
    fm, shape, om, ze, b, freq, H, B = _stairway_pose_case()
    a_lobes = directional_lobes(freq, H, B, 3, rpm_min=rpm * 0.999, rpm_max=rpm * 1.001,
                                n_rpm=3).a_lim_mm[1]
    a_sim = simulated_boundary(fm, shape, SLOT, rpm, 0.08, (1.0, 0.0, 0.0), om, ze, b,
                               0.3 * a_lobes, 2.0 * a_lobes)
    return a_sim, a_lobes


def test_simulated_boundary_matches_the_lobes_at_the_robots_pose():
    """The stairway pose's 24 modes (11.96 ... 685 Hz): the time-domain boundary (the
    simulation's own loop, the surface-memory chip, started from the static deflection,
    unstable when the vibration grows over 50 revolutions, bisection, 0.01 mm map bins)
    against the 3-D zero-order lobes (directional_lobes with the axial row; the slot's
    a_e/D = 1 is above the semi-discretisation's 0.2) at 3000 1/min: measured 0.886 mm
    against 0.889 mm (-0.4 %). Asserted 10 %. The other speeds: the slow test below."""
    a_sim, a_lobes = _robot_pose_agreement(3000.0)
    assert abs(a_sim / a_lobes - 1.0) <= 0.10, (a_sim, a_lobes)


@pytest.mark.slow
@pytest.mark.parametrize("rpm, measured", [(4000.0, 0.025), (5310.0, 0.048),
                                           (6372.0, 0.096), (8000.0, 0.041),
                                           (10000.0, 0.036)])
def test_simulated_boundary_matches_the_lobes_at_the_robots_pose_slow(rpm, measured):
    """As above at the stairway's speeds (5310 1/min programmed, 6372 1/min the design's)
    and around them. Measured sim / lobes - 1: +2.5 % (4000: 1.655 / 1.615 mm), +4.8 %
    (5310: 3.345 / 3.193 mm), +9.6 % (6372: 5.628 / 5.135 mm, beside the lobes' kink at
    6200 1/min where two modes trade the minimum), +4.1 % (8000: 6.152 / 5.908 mm),
    +3.6 % (10000: 7.789 / 7.516 mm). Asserted 10 % at every speed."""
    a_sim, a_lobes = _robot_pose_agreement(rpm)
    assert abs(a_sim / a_lobes - 1.0) <= 0.10, (a_sim, a_lobes)


def test_a_runaway_with_the_surface_memory_stays_bounded_by_the_chip_cap():
    """The surface memory alone does not bound every runaway: a 12 mm slot (30 mm flutes)
    at 3000 1/min against one soft mode along y (100 Hz, 2 %, 1e3 N/mm), from rest, grows
    to 3e148 mm in 40 revolutions with the chip uncapped (h_max = inf): far above the feed
    per tooth the chip against the deepest earlier surface is homogeneous in the
    displacement. With the default cap (the cutter's radius) it stays finite (measured
    28.6 mm, peak force 45 kN, 24 585 capped chips: not a prediction, a flagged runaway;
    asserted finite, < 100 mm and counted). At 8 mm the same mode stays below the cap
    (4.6 mm, nothing capped): the cap changes nothing there."""
    shape = ToolShape(12.0, 0.0, 30.0)
    fm = ForceModel(flute_segments(shape, 3, 45.0), TABLE3)
    w, b = _mode(1, 100.0, 1.0e3)
    deep = lateral_window_map(shape, 12.0, *SLOT)
    free = steady_cut(fm, deep, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 40,
                      h_max_mm=math.inf)
    assert not np.all(np.abs(free.u) < 1e6)  # ran away (or overflowed)
    capped = steady_cut(fm, deep, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 40)
    assert np.all(np.isfinite(capped.u)) and np.abs(capped.u).max() < 100.0
    assert capped.capped > 1000
    mid = lateral_window_map(shape, 8.0, *SLOT)
    a = steady_cut(fm, mid, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 40)
    z = steady_cut(fm, mid, 3000.0, 0.08, (1.0, 0, 0), [w], [0.02], b, 40, h_max_mm=math.inf)
    assert a.capped == 0 and np.array_equal(a.u, z.u)
