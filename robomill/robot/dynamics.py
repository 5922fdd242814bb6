"""Dynamics of the flexible robot: mass matrix, elastic modes, forward dynamics and TCP
frequency response functions (simulated from the modes, or read from files).

Units: Pinocchio runs in mm, s, N, so masses are in tonnes and rotational inertias in
t*mm^2 = N*mm*s^2; angular frequencies in rad/s, frequencies in Hz, FRFs in mm/N.

Elastic modes around a pose q (actuated axes held by their position control, 24 elastic
rotations free): ``M_e e'' + D e' + K e = J_e^T F``, M_e = the elastic block of the
joint-space mass matrix (CRBA) at q, K = diag(Table 2), D modal with one damping ratio.
With mass-normalised modes Phi (Phi^T M_e Phi = I, Phi^T K Phi = diag(omega_r^2)) the TCP
receptance in world axes is

    H(omega) = sum_r  (J_t phi_r)(J_t phi_r)^T / (omega_r^2 - omega^2 + 2 i zeta omega_r omega)

with J_t the translational rows of J_e; at omega = 0 it is J_t K^-1 J_t^T, the
translational block of the static compliance C(q).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robomill.errors import DataFileError, RobomillIOError

from .model import RobotModel


# ----------------------------------------------------------------------------------------
# rigid-body quantities from Pinocchio
# ----------------------------------------------------------------------------------------

def mass_matrix(robot: RobotModel, q: np.ndarray, elastic_rad: np.ndarray | None = None) -> np.ndarray:
    """Joint-space mass matrix (30x30, CRBA) in Pinocchio's coordinate order
    (``robot.q_index`` for the axes, ``robot.elastic_index`` for the elastic rotations);
    N*mm*s^2/rad^2."""
    import pinocchio as pin
    data = robot.pin_model.createData()
    M = np.array(pin.crba(robot.pin_model, data, robot.pin_configuration(q, elastic_rad)))
    return np.triu(M) + np.triu(M, 1).T


def axes_mass_matrix(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The 6x6 block of the actuated axes q1..q6 (rigid robot)."""
    M = mass_matrix(robot, q)
    return M[np.ix_(robot.q_index, robot.q_index)]


def forward_dynamics(robot: RobotModel, x: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Accelerations (30,) of Pinocchio's coordinates from ABA, with gravity of the file.
    ``tau`` are generalised forces on all 30 coordinates (N*mm); put external TCP wrenches
    in as ``tcp_jacobian_full^T @ wrench`` (see :func:`generalized_forces`), not as
    Pinocchio ``fext`` (those are in each joint's local frame)."""
    import pinocchio as pin
    data = robot.pin_model.createData()
    return np.array(pin.aba(robot.pin_model, data, np.asarray(x, float), np.asarray(v, float),
                            np.asarray(tau, float)))


def generalized_forces(robot: RobotModel, x: np.ndarray, v: np.ndarray,
                       wrench: np.ndarray | None = None, tau_axes: np.ndarray | None = None,
                       elastic_damping: np.ndarray | None = None) -> np.ndarray:
    """tau = tau_act + tau_stiff + tau_ext (the paper's sum) on the 30 coordinates:
    ``tau_axes`` on the axes; ``-K e - D e'`` on the elastic rotations (D = ``elastic_damping``,
    24x24, e.g. :meth:`ElasticModes.damping_matrix`; none if omitted); ``J^T wrench`` for a
    wrench [N, N*mm] acting on the tool at the TCP, world axes."""
    import pinocchio as pin
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    tau = np.zeros(robot.pin_model.nv)
    if tau_axes is not None:
        tau[robot.q_index] += np.asarray(tau_axes, float)
    ie = robot.elastic_index
    tau[ie] -= robot.stiffness_Nmm_per_rad * x[ie]
    if elastic_damping is not None:
        tau[ie] -= np.asarray(elastic_damping, float) @ v[ie]
    if wrench is not None:
        data = robot.pin_model.createData()
        J = pin.computeFrameJacobian(robot.pin_model, data, x, robot.tcp_frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        tau += np.asarray(J).T @ np.asarray(wrench, float)
    return tau


# ----------------------------------------------------------------------------------------
# elastic modes and simulated FRFs
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ElasticModes:
    """Undamped modes of the 24 elastic rotations at a pose (ascending frequency)."""

    q: np.ndarray
    frequencies_hz: np.ndarray  # (24,)
    shapes: np.ndarray  # (24, 24), columns mass-normalised: Phi^T M_e Phi = I
    M_e: np.ndarray  # (24, 24) N*mm*s^2/rad^2
    K_e: np.ndarray  # (24, 24) N*mm/rad (diagonal)
    tcp_participation: np.ndarray  # (6, 24): J_e @ Phi, TCP twist per unit modal coordinate
    damping_ratio: float

    @property
    def omega_rad_s(self) -> np.ndarray:
        return 2.0 * math.pi * self.frequencies_hz

    def damping_matrix(self) -> np.ndarray:
        """Modal damping D = M_e Phi diag(2 zeta omega_r) Phi^T M_e (24x24, N*mm*s/rad)."""
        MP = self.M_e @ self.shapes
        return MP @ np.diag(2.0 * self.damping_ratio * self.omega_rad_s) @ MP.T

    def frf(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """TCP receptance H(f) (n, 3, 3) complex, mm/N, world axes."""
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=np.float64))
        w = 2.0 * math.pi * f[:, None]
        wr = self.omega_rad_s[None, :]
        den = wr * wr - w * w + 2j * self.damping_ratio * wr * w  # (n, 24)
        from . import _kernels
        P = np.ascontiguousarray(self.tcp_participation[:3], dtype=np.float64)  # (3, 24)
        out = np.empty((len(f), 3, 3), dtype=np.complex128)
        # np.einsum("ir,jr,nr->nij", P, P, 1.0 / den) bit for bit, ~4x faster
        _kernels.modal_receptance(P, np.ascontiguousarray(1.0 / den), out)
        return out


def elastic_modes(robot: RobotModel, q: np.ndarray, damping_ratio: float | None = None) -> ElasticModes:
    """Modes of ``M_e e'' + K e = 0`` at the model angles q."""
    from scipy.linalg import eigh
    zeta = robot.description.damping_ratio if damping_ratio is None else float(damping_ratio)
    if not 0.0 <= zeta < 1.0:
        raise ValueError(f"damping ratio {zeta} must be in [0, 1)")
    M = mass_matrix(robot, q)
    ie = robot.elastic_index
    Me = M[np.ix_(ie, ie)]
    Ke = np.diag(robot.stiffness_Nmm_per_rad)
    w2, Phi = eigh(Ke, Me)
    w2 = np.clip(w2, 0.0, None)
    Je = robot.elastic_jacobian(q)
    return ElasticModes(q=np.asarray(q, float).copy(), frequencies_hz=np.sqrt(w2) / (2 * math.pi),
                        shapes=Phi, M_e=Me, K_e=Ke, tcp_participation=Je @ Phi,
                        damping_ratio=zeta)


def simulated_frf(robot: RobotModel, q: np.ndarray, frequencies_hz: np.ndarray,
                  damping_ratio: float | None = None) -> np.ndarray:
    """H(f) at the TCP (n, 3, 3) complex, mm/N, world axes, from the elastic modes."""
    return elastic_modes(robot, q, damping_ratio).frf(frequencies_hz)


# ----------------------------------------------------------------------------------------
# FRFs from files
# ----------------------------------------------------------------------------------------

FRF_CSV_COLUMNS = ("freq_hz", "re_hxx", "im_hxx", "re_hxy", "im_hxy",
                   "re_hyx", "im_hyx", "re_hyy", "im_hyy")


@dataclass(frozen=True)
class MeasuredFRF:
    """A measured direct TCP FRF, 2x2 (x, y of the measurement's axes), mm/N."""

    frequencies_hz: np.ndarray  # (n,), strictly increasing
    H: np.ndarray  # (n, 2, 2) complex
    source: str = ""

    def at(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """Linear interpolation of real and imaginary parts (inside the measured band)."""
        f = np.atleast_1d(np.asarray(frequencies_hz, float))
        if f.min() < self.frequencies_hz[0] or f.max() > self.frequencies_hz[-1]:
            raise ValueError(f"frequencies outside the measured band "
                             f"[{self.frequencies_hz[0]}, {self.frequencies_hz[-1]}] Hz")
        out = np.empty((f.size, 2, 2), complex)
        for i in range(2):
            for j in range(2):
                out[:, i, j] = (np.interp(f, self.frequencies_hz, self.H[:, i, j].real)
                                + 1j * np.interp(f, self.frequencies_hz, self.H[:, i, j].imag))
        return out


def read_frf_csv(path: str | Path) -> MeasuredFRF:
    """Read the documented FRF CSV: one row per frequency, 9 comma-separated numbers
    ``freq_hz, Re Hxx, Im Hxx, Re Hxy, Im Hxy, Re Hyx, Im Hyx, Re Hyy, Im Hyy`` (Hz, mm/N).
    Lines starting with ``#`` and one header line of names are skipped; frequencies must
    increase strictly."""
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise RobomillIOError(f"{where}: cannot read the FRF file: {e}") from e
    rows = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split(",")]
        if not rows and parts and parts[0].lower().startswith(("freq", "f_", "f ")):
            continue  # header line
        if len(parts) != len(FRF_CSV_COLUMNS):
            raise DataFileError(f"expected {len(FRF_CSV_COLUMNS)} columns, found {len(parts)}",
                                file=where, line=lineno, text=raw,
                                expected=", ".join(FRF_CSV_COLUMNS))
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise DataFileError("not a number", file=where, line=lineno, text=raw) from None
        if not all(math.isfinite(v) for v in vals):
            raise DataFileError("NaN or infinity", file=where, line=lineno, text=raw)
        if vals[0] < 0 or (rows and not vals[0] > rows[-1][0]):
            raise DataFileError("frequencies must be >= 0 and strictly increasing",
                                file=where, line=lineno, text=raw)
        rows.append(vals)
    if len(rows) < 2:
        raise DataFileError("an FRF needs at least 2 frequency rows", file=where)
    a = np.array(rows)
    H = np.empty((a.shape[0], 2, 2), complex)
    H[:, 0, 0] = a[:, 1] + 1j * a[:, 2]
    H[:, 0, 1] = a[:, 3] + 1j * a[:, 4]
    H[:, 1, 0] = a[:, 5] + 1j * a[:, 6]
    H[:, 1, 1] = a[:, 7] + 1j * a[:, 8]
    return MeasuredFRF(a[:, 0].copy(), H, where)


def frf_csv_text(frequencies_hz: np.ndarray, H: np.ndarray) -> str:
    """The documented CSV (header + rows) of the x, y block of H (n, >=2, >=2); readable by
    :func:`read_frf_csv`. Fixed 9 significant digits, ``\\n`` line ends."""
    f = np.asarray(frequencies_hz, float)
    lines = [",".join(FRF_CSV_COLUMNS)]
    for n in range(f.size):
        h = H[n]
        vals = [f[n], h[0, 0].real, h[0, 0].imag, h[0, 1].real, h[0, 1].imag,
                h[1, 0].real, h[1, 0].imag, h[1, 1].real, h[1, 1].imag]
        lines.append(",".join(f"{v:.9g}" for v in vals))
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Mode:
    frequency_hz: float
    damping_ratio: float
    stiffness_N_per_mm: float
    direction_workpiece: np.ndarray  # unit (3,)


@dataclass(frozen=True)
class ModalFRF:
    """An FRF given by modal parameters (one single-degree-of-freedom mode per entry, each
    acting along a unit direction of the workpiece frame)."""

    modes: tuple[Mode, ...]
    source: str = ""

    def frf_workpiece(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """H (n, 3, 3) complex, mm/N, workpiece axes:
        sum_m d_m d_m^T / (k_m (1 - r^2 + 2 i zeta_m r)), r = f / f_m."""
        f = np.atleast_1d(np.asarray(frequencies_hz, float))
        H = np.zeros((f.size, 3, 3), complex)
        for m in self.modes:
            r = f / m.frequency_hz
            g = 1.0 / (m.stiffness_N_per_mm * (1.0 - r * r + 2j * m.damping_ratio * r))
            H += g[:, None, None] * np.outer(m.direction_workpiece, m.direction_workpiece)
        return H

    def frf_world(self, frequencies_hz: np.ndarray, world_R_workpiece: np.ndarray) -> np.ndarray:
        R = np.asarray(world_R_workpiece, float)
        return np.einsum("ia,nab,jb->nij", R, self.frf_workpiece(frequencies_hz), R)


def read_modal_toml(path: str | Path) -> ModalFRF:
    """Read a modal TOML: one ``[[mode]]`` table per mode with ``frequency_hz`` (> 0),
    ``damping_ratio`` (in [0, 1)), ``stiffness_N_per_mm`` (> 0) and ``direction`` (a unit
    vector in the workpiece frame; normalised if within 1e-3 of unit length)."""
    where = str(path)
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise RobomillIOError(f"{where}: cannot read the modal file: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise DataFileError(f"not valid TOML: {e}", file=where) from e
    raw = doc.get("mode")
    if not isinstance(raw, list) or not raw:
        raise DataFileError("field 'mode' is missing: need at least one [[mode]] table",
                            file=where)
    modes = []
    for i, t in enumerate(raw):
        w = f"mode[{i}]."

        def num(key: str) -> float:
            v = t.get(key) if isinstance(t, dict) else None
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DataFileError(f"field '{w}{key}' is missing or not a finite number",
                                    file=where, text=None if v is None else str(v))
            return float(v)

        fr, z, k = num("frequency_hz"), num("damping_ratio"), num("stiffness_N_per_mm")
        if not fr > 0:
            raise DataFileError(f"field '{w}frequency_hz' must be > 0", file=where, text=str(fr))
        if not 0 <= z < 1:
            raise DataFileError(f"field '{w}damping_ratio' must be in [0, 1)", file=where,
                                text=str(z))
        if not k > 0:
            raise DataFileError(f"field '{w}stiffness_N_per_mm' must be > 0", file=where,
                                text=str(k))
        d = t.get("direction")
        if (not isinstance(d, list) or len(d) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in d)):
            raise DataFileError(f"field '{w}direction' must be a list of 3 numbers",
                                file=where, text=None if d is None else str(d))
        dv = np.array(d, float)
        n = float(np.linalg.norm(dv))
        if abs(n - 1.0) > 1e-3:
            raise DataFileError(f"field '{w}direction' must be a unit vector (length {n:.6g})",
                                file=where, text=str(d))
        modes.append(Mode(fr, z, k, dv / n))
    return ModalFRF(tuple(modes), where)
