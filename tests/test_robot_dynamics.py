"""Dynamics: mass matrix, elastic modes, ABA, simulated FRFs and the FRF file readers.

Tolerances: the eigen-decomposition and the mass matrix are O(1e6) numbers with ~1e-16
relative rounding; 1e-9 relative leaves room for the conditioning of the 24x24 problem
(ratio of extreme eigenvalues ~1e4) without hiding a wrong unit (1e3) or a missing term.
"""

import math

import numpy as np
import pytest

from robomill.robot.dynamics import (axes_mass_matrix, elastic_modes, forward_dynamics,
    frf_csv_text, generalized_forces, mass_matrix, read_frf_csv, read_modal_toml, simulated_frf)
from robomill.errors import DataFileError
from robomill.robot.model import default_robot

POSES_DEG = {
    "mastering": (0, -90, 90, 0, 0, 0),
    "milling_front": (0, -65, 137.7, 0, -72.7, 0),
    "side_reach": (90, -45, 100, 30, 60, -20),
}


@pytest.fixture(scope="module")
def robot():
    return default_robot(150.0)


def test_mass_matrix_symmetric_positive(robot):
    q = robot.q_from_axes(np.radians([20, -70, 110, 40, 50, 60]))
    M = mass_matrix(robot, q)
    assert M.shape == (30, 30) and np.abs(M - M.T).max() == 0
    ev = np.linalg.eigvalsh(M)
    # positive definite thanks to the drive inertias on the axes (q and the elastic z
    # rotation of a frame turn the same bodies about the same line)
    assert ev.min() > 0
    assert np.linalg.eigvalsh(axes_mass_matrix(robot, q)).min() > 0


def test_a1_inertia_from_the_bodies(robot):
    """M[A1, A1] = sum over the bodies of their inertia about the A1 axis (world z through
    the origin): R I R^T (zz) + m (x^2 + y^2), with the masses of the description in t and
    mm (parallel axis theorem, computed here without Pinocchio)."""
    q = robot.q_from_axes(np.radians([35, -60, 120, 30, 45, 10]))
    P = robot.frame_poses(q)
    d = robot.description
    bodies = [(P[i], f.body) for i, f in enumerate(d.frames)] + [(P[7], d.payload)]
    Izz = 0.0
    for T, b in bodies:
        R = T[:3, :3]
        c = T[:3, :3] @ np.asarray(b.com_mm) + T[:3, 3]
        Izz += 1e-3 * ((R @ b.inertia_kg_mm2() @ R.T)[2, 2] + b.mass_kg * (c[0] ** 2 + c[1] ** 2))
    Izz += 1e-3 * d.axes[0].reflected_inertia_kg_mm2  # the A1 drive (armature)
    M = mass_matrix(robot, q)
    i1 = robot.q_index[0]
    assert M[i1, i1] == pytest.approx(Izz, rel=1e-12)
    # the elastic z rotation of frame 1 turns the same bodies, without the drive
    assert M[robot.elastic_index[2], robot.elastic_index[2]] == pytest.approx(
        Izz - 1e-3 * d.axes[0].reflected_inertia_kg_mm2, rel=1e-12)


def test_modes_orthonormal_and_static_limit(robot):
    for name, a in POSES_DEG.items():
        q = robot.q_from_axes(np.radians(a))
        m = elastic_modes(robot, q)
        Phi = m.shapes
        assert np.abs(Phi.T @ m.M_e @ Phi - np.eye(24)).max() < 1e-9
        w2 = (2 * math.pi * m.frequencies_hz) ** 2
        assert np.abs(Phi.T @ m.K_e @ Phi - np.diag(w2)).max() < 1e-9 * w2.max()
        H0 = m.frf([0.0])[0]
        C = robot.compliance(q)[:3, :3]
        assert np.abs(H0.imag).max() == 0
        assert np.abs(H0.real - C).max() < 1e-9 * np.abs(C).max(), name


def test_lowest_modes_in_machining_robot_range(robot):
    """Heavy machining robots have their lowest structural modes at roughly 10-40 Hz
    (docs/robot.md). The first mode lies in 5-40 Hz at the three poses, the third above
    the second; the values are printed in docs/robot.md."""
    for name, a in POSES_DEG.items():
        f = elastic_modes(robot, robot.q_from_axes(np.radians(a))).frequencies_hz
        assert 5.0 < f[0] < 40.0, (name, f[:4])
        assert np.all(np.diff(f) >= 0)


def test_frf_equals_direct_solution(robot):
    """Slow twin: H(w) = J_t (K - w^2 M_e + i w D)^-1 J_t^T with the same modal D."""
    q = robot.q_from_axes(np.radians(POSES_DEG["milling_front"]))
    m = elastic_modes(robot, q, damping_ratio=0.04)
    D = m.damping_matrix()
    Jt = robot.elastic_jacobian(q)[:3]
    f = np.array([0.5, 7.0, 12.3, 30.0, 80.0])
    H = m.frf(f)
    for n, fn in enumerate(f):
        w = 2 * math.pi * fn
        G = np.linalg.solve(m.K_e - w * w * m.M_e + 1j * w * D, Jt.T)
        ref = Jt @ G
        assert np.abs(H[n] - ref).max() < 1e-9 * np.abs(ref).max()
    assert simulated_frf(robot, q, f, 0.04) == pytest.approx(H)


def test_frf_kernel_is_the_einsum_bit_for_bit(robot):
    """ElasticModes.frf sums the modes in a numba kernel (issue 15: einsum's generic
    three-operand loop was ~1 s of design on the pocket sample): the same numbers bit for
    bit as the former np.einsum("ir,jr,nr->nij", P, P, 1 / den), at two poses on the
    lobes' frequency grid and at single frequencies."""
    from robomill.cutting.lobes import frf_grid
    for pose, zeta in (("milling_front", 0.05), ("milling_front", 0.013)):
        q = robot.q_from_axes(np.radians(POSES_DEG[pose]))
        m = elastic_modes(robot, q, damping_ratio=zeta)
        for f in (frf_grid(m.frequencies_hz, m.damping_ratio), np.array([12.5]),
                  np.zeros(0)):
            w = 2.0 * math.pi * f[:, None]
            wr = m.omega_rad_s[None, :]
            den = wr * wr - w * w + 2j * m.damping_ratio * wr * w
            P = m.tcp_participation[:3]
            ref = np.einsum("ir,jr,nr->nij", P, P, 1.0 / den)
            H = m.frf(f)
            assert H.shape == ref.shape and H.dtype == ref.dtype
            assert H.tobytes() == ref.tobytes()


def test_frf_peak_at_mode_and_damping(robot):
    q = robot.q_from_axes(np.radians(POSES_DEG["mastering"]))
    m = elastic_modes(robot, q, damping_ratio=0.02)
    f = np.linspace(1, 60, 3000)
    H = m.frf(f)
    mag = np.abs(H[:, 0, 0]) + np.abs(H[:, 1, 1]) + np.abs(H[:, 2, 2])
    fpk = f[int(np.argmax(mag))]
    assert min(abs(fpk - fr) for fr in m.frequencies_hz[:6]) < 0.2
    # reciprocity: H is symmetric (receptance of a conservative structure)
    assert np.abs(H - H.transpose(0, 2, 1)).max() < 1e-15 * np.abs(H).max() + 1e-30


def test_aba_matches_crba(robot):
    import pinocchio as pin
    rng = np.random.default_rng(4)
    q = robot.q_from_axes(np.radians([10, -60, 100, 20, 30, 40]))
    x = robot.pin_configuration(q, rng.normal(scale=1e-4, size=24))
    v = rng.normal(scale=0.1, size=30)
    wrench = np.array([100.0, -50.0, 200.0, 1e3, 0.0, -2e3])
    tau = generalized_forces(robot, x, v, wrench=wrench, tau_axes=rng.normal(size=6) * 1e6)
    a = forward_dynamics(robot, x, v, tau)
    data = robot.pin_model.createData()
    M = np.array(pin.crba(robot.pin_model, data, x))  # includes the drive inertias
    M = np.triu(M) + np.triu(M, 1).T
    assert np.linalg.eigvalsh(M).min() > 0
    nle = np.array(pin.nonLinearEffects(robot.pin_model, data, x, v))
    ref = np.linalg.solve(M, tau - nle)
    assert np.abs(a - ref).max() < 1e-7 * np.abs(ref).max()
    # the stiffness and the wrench terms
    t0 = generalized_forces(robot, x, v)
    assert t0[robot.elastic_index] == pytest.approx(-robot.stiffness_Nmm_per_rad * x[robot.elastic_index])
    J = np.array(pin.computeFrameJacobian(robot.pin_model, data, x, robot.tcp_frame_id,
                                          pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
    assert generalized_forces(robot, x, v, wrench=wrench) - t0 == pytest.approx(J.T @ wrench)


# --------------------------------------------------------------------------- files

def test_frf_csv_round_trip(tmp_path, robot):
    q = robot.q_from_axes(np.radians(POSES_DEG["mastering"]))
    f = np.linspace(1.0, 100.0, 50)
    H = simulated_frf(robot, q, f)
    p = tmp_path / "frf.csv"
    p.write_text("# simulated\n" + frf_csv_text(f, H))
    m = read_frf_csv(p)
    assert m.frequencies_hz == pytest.approx(f)
    assert np.abs(m.H - H[:, :2, :2]).max() < 1e-8 * np.abs(H).max()
    # interpolation: exact at the rows, linear between them
    fr = m.frequencies_hz
    assert m.at(fr[3:5]) == pytest.approx(m.H[3:5], rel=1e-12)
    assert m.at([(fr[3] + fr[4]) / 2])[0] == pytest.approx((m.H[3] + m.H[4]) / 2, rel=1e-12)
    with pytest.raises(ValueError):
        m.at([200.0])


@pytest.mark.parametrize("body,line,what", [
    ("freq_hz,a\n1,2,3\n", 2, "columns"),
    ("1,0,0,0,0,0,0,0,x\n2,0,0,0,0,0,0,0,0\n", 1, "not a number"),
    ("2,0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0,0\n", 2, "increasing"),
])
def test_frf_csv_errors(tmp_path, body, line, what):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(DataFileError) as e:
        read_frf_csv(p)
    assert f"{p}:{line}:" in str(e.value) and what in str(e.value)


def test_modal_toml(tmp_path):
    p = tmp_path / "modes.toml"
    p.write_text("[[mode]]\nfrequency_hz = 20.0\ndamping_ratio = 0.05\n"
                 "stiffness_N_per_mm = 2000.0\ndirection = [1.0, 0.0, 0.0]\n"
                 "[[mode]]\nfrequency_hz = 35.0\ndamping_ratio = 0.03\n"
                 "stiffness_N_per_mm = 5000.0\ndirection = [0.0, 0.6, 0.8]\n")
    mf = read_modal_toml(p)
    H0 = mf.frf_workpiece([0.0])[0].real
    ref = np.outer([1, 0, 0], [1, 0, 0]) / 2000 + np.outer([0, .6, .8], [0, .6, .8]) / 5000
    assert H0 == pytest.approx(ref, abs=1e-15)
    # at resonance a single mode has |H| = 1 / (2 zeta k)
    assert abs(mf.frf_workpiece([20.0])[0, 0, 0]) == pytest.approx(1 / (2 * 0.05 * 2000), rel=1e-12)
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    Hw = mf.frf_world([0.0], Rz)[0].real
    assert Hw[1, 1] == pytest.approx(1 / 2000 + 0)  # workpiece x is world y


@pytest.mark.parametrize("text,field", [
    ("x = 1\n", "mode"),
    ("[[mode]]\nfrequency_hz = -1.0\ndamping_ratio = 0.05\nstiffness_N_per_mm = 1.0\n"
     "direction = [1.0, 0.0, 0.0]\n", "mode[0].frequency_hz"),
    ("[[mode]]\nfrequency_hz = 10.0\ndamping_ratio = 0.05\nstiffness_N_per_mm = 1.0\n"
     "direction = [1.0, 1.0, 0.0]\n", "mode[0].direction"),
    ("[[mode]]\nfrequency_hz = 10.0\nstiffness_N_per_mm = 1.0\n"
     "direction = [1.0, 0.0, 0.0]\n", "mode[0].damping_ratio"),
])
def test_modal_toml_errors(tmp_path, text, field):
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(DataFileError) as e:
        read_modal_toml(p)
    assert f"'{field}'" in str(e.value)
