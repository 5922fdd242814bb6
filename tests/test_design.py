import math

import numpy as np
import pytest

from robomill.design.design import (case_lobes, choose_immersion, choose_speed, cut_frame,
    lobe_coefficients, mean_cut_force_tool, occupancy_map, planar_frf, project_frf,
    straight_cut_map)
from robomill.cutting.flutes import flute_segments
from robomill.cutting.forces import ForceModel
from robomill.cutting.lobes import Lobes
from robomill.cutting.materials import get_material
from robomill.cutting.toolshape import ToolShape


def test_lobe_coefficients_from_table3():
    kt, kr = lobe_coefficients(get_material().coefficients)
    assert kt == pytest.approx(672.0) and kr == pytest.approx(76.5 / 672.0)


def test_cut_frame_and_projection():
    E = cut_frame([1, 1, 0.3], [0, 0, 1])
    np.testing.assert_allclose(E[:, 0], [2 ** -0.5, 2 ** -0.5, 0])
    np.testing.assert_allclose(E[:, 1], [-(2 ** -0.5), 2 ** -0.5, 0])
    H = np.zeros((1, 3, 3), complex)
    H[0] = np.diag([1.0, 5.0, 2.0])
    H2 = project_frf(H, E)[0]
    np.testing.assert_allclose(H2, [[3, 2], [2, 3]])
    # the same as turning a measured planar FRF by 45 degrees
    np.testing.assert_allclose(planar_frf(H[:, :2, :2], math.pi / 4)[0], H2)
    with pytest.raises(ValueError):
        cut_frame([0, 0, 1], [0, 0, 1])


def test_occupancy_map():
    # a square loop: 10 mm along +x, 20 along +y, 10 along -x, then a 5 mm plunge
    p = np.array([[0, 0, 0], [10, 0, 0], [10, 20, 0], [0, 20, 0], [0, 20, -5.0]])
    ax = np.tile([0, 0, 1.0], (5, 1))
    occ = occupancy_map(p, ax, np.ones(5, bool), np.eye(3), bin_deg=10)
    assert occ.length_mm[0] == pytest.approx(10) and occ.length_mm[9] == pytest.approx(20)
    assert occ.length_mm[18] == pytest.approx(10) and occ.plunge_mm == pytest.approx(5)
    assert occ.length_mm.sum() == pytest.approx(40)
    # a placement rotated by 90 degrees turns the directions
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    occ2 = occupancy_map(p, ax, np.ones(5, bool), Rz, bin_deg=10)
    assert occ2.length_mm[9] == pytest.approx(10) and occ2.length_mm[18] == pytest.approx(20)


def test_straight_cut_map_immersion():
    shape = ToolShape(12.0, 0.0, 30.0)
    m = straight_cut_map(shape, 12.0, 6.0, True)
    cols = m.any(axis=0)
    # lateral face from s = 6 to s = 6 + 6 mm (60 bins of 0.1 mm)
    assert cols.sum() == 60 and cols[60] and cols[119] and not cols[120]
    assert m[:, 60].sum() == 180  # the front half
    down = straight_cut_map(shape, 3.0, 6.0, True)[:, 60]
    up = straight_cut_map(shape, 3.0, 6.0, False)[:, 60]
    # a_e = R/2: a 60 degree arc from the side point towards the front, on the right
    # (270..330 deg) for down milling and on the left (30..90 deg) for up milling
    assert down.sum() == 60 and up.sum() == 60
    assert down[270:330].all() and up[30:90].all()


def test_mean_force_of_a_straight_slot_matches_closed_form():
    """MODEL.md's closed form for a straight flute full slot (N = 3, a_p = 6, f_z = 0.08)."""
    c = get_material().coefficients
    shape = ToolShape(12.0, 0.0, 30.0)
    model = ForceModel(flute_segments(shape, 3, 0.0), c)
    F = mean_cut_force_tool(model, shape, 12.0, 6.0, True, 0.08, 5310)
    N, ap, fz = 3, 6.0, 0.08
    # feed along tool +x here, so MODEL.md's (x, y) for feed +y become (-y, x) ... map it:
    # in MODEL.md's frame (feed +y) Fx = N ap/(2pi)(2 k_ne + k_nc fz pi/2) is across the feed
    across = N * ap / (2 * math.pi) * (2 * c.k_ne + c.k_nc * fz * math.pi / 2)
    along = N * ap / (2 * math.pi) * (2 * c.k_de + c.k_dc * fz * math.pi / 2)
    axial = N * ap / (2 * math.pi) * (math.pi * c.k_te + 2 * c.k_tc * fz)
    # feed +y -> +x is a rotation by -90 deg about z: (Fx, Fy) -> (Fy, -Fx)
    np.testing.assert_allclose(F, [along, -across, axial], rtol=0.01)


def test_choose_speed_picks_the_common_stable_pocket():
    rpm = np.linspace(1000, 5000, 401)
    a1 = 1.0 + 0.5 * np.sin(rpm / 300.0)
    a2 = 1.2 + 0.4 * np.cos(rpm / 500.0)
    l1, l2 = Lobes(rpm, a1, 0.5, 0.0), Lobes(rpm, a2, 0.8, 0.0)
    ch = choose_speed([l1, l2], 1500, 4500)
    env = np.minimum(a1, a2)
    inside = (rpm >= 1500) & (rpm <= 4500)
    assert ch.a_lim_mm == pytest.approx(env[inside].max(), rel=1e-3)
    assert 1500 <= ch.rpm <= 4500
    with pytest.raises(ValueError):
        choose_speed([l1], 6000, 7000)


def test_choose_immersion_prefers_the_stiff_direction():
    """With a compliance 5x larger across y than x, a cut fed along +x (whose slot force
    points mostly across the feed, along y) is best taken with a smaller a_e than a cut
    fed along +y (whose across-feed force goes to the stiff x)."""
    c = get_material().coefficients
    shape = ToolShape(12.0, 0.0, 30.0)
    model = ForceModel(flute_segments(shape, 3, 45.0), c)
    C3 = np.diag([1e-3, 5e-3, 1e-3])
    along_x = choose_immersion(model, shape, C3, [1, 0, 0], [0, 0, 1], 3.0, 0.08, 5310)
    along_y = choose_immersion(model, shape, C3, [0, 1, 0], [0, 0, 1], 3.0, 0.08, 5310)
    assert along_x.direction_deg == pytest.approx(0) and along_y.direction_deg == pytest.approx(90)
    assert along_x.deflection_per_mrr > along_y.deflection_per_mrr
    i = int(np.argmin(along_x.candidates_metric))
    assert along_x.ae_mm == along_x.candidates_ae_mm[i]


def test_case_lobes_single_mode_world():
    """A single mode along world x, cut fed along +x with the tool down: the lobes'
    minimum equals the single-mode closed form 2 k ζ (1 + ζ) / |B_xx|. Straight flutes:
    B_xx is Altintas's N K_t M_xx / (2 pi) (rel 1e-4: the FRF grid); the 45 deg helix of
    the default: B_xx of the linearised segment model (the helix raises the equivalent
    K_t and K_r: 2.60 mm against 3.66 mm)."""
    c = get_material().coefficients
    f = np.linspace(1, 200, 40001)
    k, fn, z = 2000.0, 40.0, 0.05
    H = np.zeros((len(f), 3, 3), complex)
    H[:, 0, 0] = 1 / (k * (1 - (f / fn) ** 2 + 2j * z * f / fn))
    from robomill.cutting.lobes import mean_directional_factor, tool_directional_factor
    lb = case_lobes(H, f, [1, 0, 0], [0, 0, 1], c, 3, 12.0, 12.0, True, 100, 3000,
                    helix_deg=0.0)
    kt, kr = lobe_coefficients(c)
    h0 = mean_directional_factor(0.0, math.pi, kr, kt, 3)[0, 0]
    assert lb.a_lim_min_mm == pytest.approx(2 * k * z * (1 + z) / abs(h0), rel=1e-4)
    lb = case_lobes(H, f, [1, 0, 0], [0, 0, 1], c, 3, 12.0, 12.0, True, 100, 3000)
    B = tool_directional_factor(c, 12.0, 3, 45.0, 0.0, math.pi)
    assert lb.a_lim_min_mm == pytest.approx(2 * k * z * (1 + z) / abs(B[0, 0]), rel=1e-4)


def test_material_names_as_apt_annotations_write_them():
    assert get_material("EN-AW-2007").name == get_material("en aw 2007").name == "EN AW-2007"


def test_cut_side_against_the_step_by_step_twin():
    """design's side of the cut (right of the feed: down milling with M03) for all engaged
    volume steps at once against the former loop (tool_frame, v_tool x z . r per step):
    the same numbers to 1e-12 of the speed (rounding only), 0 where not engaged; tilted
    axes, any x_ref, any arc."""
    from robomill.design.design import cut_side, cut_side_exact
    rng = np.random.default_rng(7)
    n = 400
    axis = rng.normal(size=(n, 3))
    axis[: n // 2] = [0.0, 0.0, 1.0]
    x_ref = rng.normal(size=(n, 3))
    x_ref[: n // 4] = [1.0, 0.0, 0.0]
    v = rng.normal(size=(n, 3)) * 30.0
    mid = rng.uniform(-4.0, 8.0, n)
    engaged = rng.random(n) < 0.7
    got = cut_side(axis, x_ref, v, mid, engaged)
    idx = np.flatnonzero(engaged)
    want = cut_side_exact(axis, x_ref, v, mid, idx)
    np.testing.assert_allclose(got[idx], want, rtol=0, atol=1e-12 * np.abs(v).max())
    assert np.all(got[~engaged] == 0.0)
    bad = x_ref.copy()
    bad[idx[3]] = 2.0 * axis[idx[3]]
    with pytest.raises(ValueError, match="parallel"):
        cut_side(axis, bad, v, mid, engaged)


def test_down_milling_decides_near_ties_with_the_exact_sides():
    """A sum of side x a_e within rounding of 0 is decided by the step-by-step values."""
    from robomill.design.design import down_milling
    side = np.array([1.0, -1.0, 0.5])
    ae = np.array([2.0, 2.0, 0.0])
    asked = []

    def exact(ix):
        asked.append(list(ix))
        return np.array([1.0, -1.0 - 1e-12, 0.5])[ix]

    assert down_milling(side, ae, np.arange(3), exact) is False  # the exact sum is < 0
    assert asked == [[0, 1, 2]]
    asked.clear()
    assert down_milling(np.array([1.0, -0.5, 0.0]), ae, np.arange(3), exact) is True
    assert asked == []  # no tie: the fast values decide


def test_project_frf_kernel_is_the_einsum_bit_for_bit():
    """project_frf's E^T H E in a numba kernel: the same numbers bit for bit as the former
    np.einsum("ai,fab,bj->fij", E, H, E) for the 3x2 and 3x3 cut frames (random FRFs and
    frames), and the einsum itself for other types and shapes (a real H; a mismatch
    raises)."""
    from robomill.design.design import cut_frame3
    rng = np.random.default_rng(3)
    H = rng.normal(size=(5000, 3, 3)) + 1j * rng.normal(size=(5000, 3, 3))
    for fd, ax in (([1.0, 0.2, 0.0], [0.0, 0.0, 1.0]), ([0.3, -1.0, 0.1], [0.2, 0.1, 0.9])):
        for E in (cut_frame(fd, ax), cut_frame3(fd, ax)):
            ref = np.einsum("ai,fab,bj->fij", E, H, E)
            got = project_frf(H, E)
            assert got.shape == ref.shape and got.tobytes() == ref.tobytes()
    Hr = H.real.copy()
    E = cut_frame([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    assert project_frf(Hr, E).tobytes() == np.einsum("ai,fab,bj->fij", E, Hr, E).tobytes()
    with pytest.raises(ValueError):
        project_frf(H[:, :2, :2], E)


def test_engaged_bins_kernel_is_numpy_sum():
    """MaterialDepth's count of engaged angle bins per map row (a numba kernel) is
    material.sum(axis=1) exactly (integer counts), on random, empty and full maps and a
    non-contiguous input made contiguous."""
    from robomill.design._kernels import engaged_bins
    rng = np.random.default_rng(11)
    for m in (rng.random((7, 360, 53)) < 0.1, np.zeros((2, 360, 5), bool),
              np.ones((3, 360, 4), bool), (rng.random((5, 360, 40)) < 0.5)[:, :, ::2]):
        out = np.empty((m.shape[0], m.shape[2]), dtype=np.int64)
        engaged_bins(np.ascontiguousarray(m), out)
        assert np.array_equal(out, m.sum(axis=1))
