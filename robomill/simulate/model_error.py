"""How much of the compensation's gain survives a robot that is not the model: the true robot
of a validation trial differs from the model in more than its stiffnesses, and the gain is
reported as a curve over the size of that difference (issue 17; docs/validation.md).

A :class:`ModelError` gives the size of each kind of difference at *level 1*; a trial at level
s draws one true robot and material with every size times s:

- the 24 bushing stiffnesses, each times U(1 - r, 1 + r); for a robot file written by
  ``robomill identify stiffness`` (its ``[identification]`` standard deviations σ), each
  stiffness k + σ·N(0, 1) instead, with σ times the level: the identified uncertainty;
- the eq. 10 coefficients, each times U(1 - c, 1 + c);
- the masses of the links and the spindle, each times U(1 - m, 1 + m), and the modal damping
  ratio times (1 + z)^U(-1, 1) (z = 1: from half to twice the file's ratio, the band of
  docs/design.md's 2-10 % around 5 %): they change the simulated dynamics;
- the flange distance (frame 8's z) by U(-f, f) mm: it changes the lever arm of the tool
  (compliance) and the kinematics;
- the kinematics: every frame's x, y, z by U(-l, l) mm and its alpha by U(-a, a) degrees, and
  every axis' zero by U(-a, a) degrees;
- lost motion in the gears: a band of width b per axis; the axis sits at -b/2 sign(tau) from
  its commanded angle, tau the torque its drive holds (gravity and the mean cutting wrench).

The deflection part of a program's error is re-simulated in full on the true robot (voxels,
forces, dynamics) by :func:`robomill.simulate.validation.machine`, the robot kinematically
nominal there (a kinematic error of 0.5 mm changes the compliance by a fraction of 1e-3:
second order). The kinematic part is the forward kinematics of the true robot minus the
model's at the commanded axes, and the lost-motion part the true robot's Jacobian times the
axis offsets; both are taken relative to their mean over the cutting samples, because the
workpiece frame is measured with the robot itself (a BASE calibration absorbs a constant
offset). The two programs share these parts, which the compensation cannot remove.

Not modelled (documented in docs/validation.md): joint stiffness that changes with load, the
spindle's run-out, and the controller's path smoothing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from robomill.cutting import CuttingCoefficients
from robomill.robot import RobotModel

from .validation import (Trial, cut_errors, cut_runs, machine, perturbed_coefficients,
                         summarise, trial_rng)


_RELATIVE = ("stiffness_rel", "coefficient_rel", "mass_rel")
MAX_REL = 0.9


@dataclass(frozen=True)
class ModelError:
    """The size of each difference between the true robot and the model at level 1."""

    stiffness_rel: float = 0.2
    coefficient_rel: float = 0.1
    mass_rel: float = 0.2
    damping_rel: float = 1.0
    flange_mm: float = 1.0
    link_mm: float = 0.5
    link_deg: float = 0.05
    backlash_deg: float = 1.0 / 60.0
    identified_std_scale: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"model error {f.name} = {v!r} must be a finite number >= 0")
        for name in _RELATIVE:
            if getattr(self, name) >= 1.0:
                raise ValueError(f"model error {name} = {getattr(self, name)} must be < 1")

    def scaled(self, level: float) -> ModelError:
        """Every size times ``level``; the relative ones of the stiffnesses, coefficients
        and masses at most :data:`MAX_REL` (a factor must stay positive)."""
        v = {f.name: getattr(self, f.name) * float(level) for f in dataclasses.fields(self)}
        for name in _RELATIVE:
            v[name] = min(v[name], MAX_REL)
        return ModelError(**v)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def stiffness_only(cls, stiffness_rel: float = 0.2, coefficient_rel: float = 0.1
                       ) -> ModelError:
        """The study of earlier versions: stiffnesses and coefficients only."""
        return cls(stiffness_rel=stiffness_rel, coefficient_rel=coefficient_rel, mass_rel=0.0,
                   damping_rel=0.0, flange_mm=0.0, link_mm=0.0, link_deg=0.0,
                   backlash_deg=0.0)


def _u(rng: np.random.Generator, half: float) -> float:
    return float(rng.uniform(-half, half)) if half > 0 else 0.0


def true_robots(robot: RobotModel, rng: np.random.Generator, err: ModelError
                ) -> tuple[RobotModel, RobotModel]:
    """(the robot the simulation machines with: stiffness, masses, damping and flange
    distance of the true robot; the true robot's kinematics as well, for the forward
    kinematics only). The draws come in a fixed order from ``rng``."""
    d = robot.description
    std = d.stiffness_std_Nmm_per_rad
    dyn_frames, kin_frames = [], []
    for i, f in enumerate(d.frames):
        if std is not None:
            k = tuple(float(max(0.05 * kk, kk + s * err.identified_std_scale
                                * rng.standard_normal()))
                      for kk, s in zip(f.stiffness_Nmm_per_rad, std[i]))
        else:
            k = tuple(float(kk * (1.0 + _u(rng, err.stiffness_rel)))
                      for kk in f.stiffness_Nmm_per_rad)
        b = f.body
        body = dataclasses.replace(b, mass_kg=float(b.mass_kg * (1.0 + _u(rng, err.mass_rel))))
        xyz = f.xyz_mm
        if i == len(d.frames) - 1:
            xyz = (xyz[0], xyz[1], xyz[2] + _u(rng, err.flange_mm))
        dyn = dataclasses.replace(f, stiffness_Nmm_per_rad=k, body=body, xyz_mm=xyz)
        dyn_frames.append(dyn)
        dxyz = tuple(x + _u(rng, err.link_mm) for x in xyz)
        kin_frames.append(dataclasses.replace(
            dyn, xyz_mm=dxyz, alpha_rad=f.alpha_rad + math.radians(_u(rng, err.link_deg))))
    payload = dataclasses.replace(
        d.payload, mass_kg=float(d.payload.mass_kg * (1.0 + _u(rng, err.mass_rel))))
    zeta = float(np.clip(d.damping_ratio * (1.0 + err.damping_rel) ** _u(rng, 1.0), 1e-4,
                         0.99))
    axes = tuple(dataclasses.replace(a, q_offset_rad=a.q_offset_rad
                                     + math.radians(_u(rng, err.link_deg))) for a in d.axes)
    dyn_d = dataclasses.replace(d, frames=tuple(dyn_frames), payload=payload,
                                damping_ratio=zeta)
    kin_d = dataclasses.replace(dyn_d, frames=tuple(kin_frames), axes=axes)
    L = robot.tool_length_mm
    return RobotModel(dyn_d, L), RobotModel(kin_d, L)


def drive_torques_Nmm(robot: RobotModel, q: np.ndarray, wrench_world: np.ndarray
                      ) -> np.ndarray:
    """(P, 6) torques the drives hold at model angles q (P, 6) under gravity and the wrench
    (P, 6: N, N*mm, robot base axes at the TCP) that acts on the tool: g(q) - J^T w
    (Pinocchio's generalized gravity on the axes; J the TCP Jacobian of the axes)."""
    import pinocchio as pin
    model = robot.pin_model
    data = model.createData()
    out = np.empty((len(q), 6))
    for i, (qi, w) in enumerate(zip(np.asarray(q, float), np.asarray(wrench_world, float))):
        x = robot.pin_configuration(qi)
        g = np.array(pin.computeGeneralizedGravity(model, data, x))[robot.q_index]
        out[i] = g - robot.tcp_jacobian(qi).T @ w
    return out


BREAKAWAY_TORQUE_NMM = 5.0e4
"""The drive torque (50 N*m, an assumption of the size of a large robot axis' friction) that
moves an axis across its lost-motion band: below it the axis stays against the flank it was
last pushed to. Without it an axis that holds no gravity torque (A1 of an upright robot)
would cross its band at every sample where the cutting torque changes sign near zero."""


def lost_motion_q_rad(torque_Nmm: np.ndarray, band_rad: float,
                      breakaway_Nmm: float = BREAKAWAY_TORQUE_NMM) -> np.ndarray:
    """Where each axis sits inside its lost-motion band along the path (samples in order):
    -band/2 sign(torque) once the torque exceeds ``breakaway_Nmm`` in that direction, the
    flank of the last such sample while it is below (a play operator); before the first such
    sample, the flank of the first one; 0 (centred) on an axis whose torque never exceeds it.
    (P, 6)."""
    t = np.asarray(torque_Nmm, dtype=np.float64)
    side = np.where(t > breakaway_Nmm, 1.0, np.where(t < -breakaway_Nmm, -1.0, np.nan))
    out = np.zeros_like(t)
    n = len(t)
    for j in range(t.shape[1]):
        col = side[:, j]
        known = np.flatnonzero(~np.isnan(col))
        if len(known) == 0:
            continue
        last = np.maximum.accumulate(np.where(~np.isnan(col), np.arange(n), -1))
        last[last < 0] = known[0]
        out[:, j] = -0.5 * band_rad * col[last]
    return out


def geometric_error_mm(robot: RobotModel, kin_robot: RobotModel, axes_rad: np.ndarray,
                       base_T_workpiece: np.ndarray, wrench_world: np.ndarray,
                       backlash_rad: float, cutting: np.ndarray) -> np.ndarray:
    """(P, 3), workpiece axes: the TCP of the true kinematics (``kin_robot``) at the
    commanded axes plus the lost-motion offsets, minus the model's TCP at the same axes;
    relative to its mean over the ``cutting`` samples (the workpiece frame is measured with
    the robot)."""
    q = robot.q_from_axes(axes_rad)
    p_model = robot.fk_batch(q)[:, :3, 3]
    q_true = kin_robot.q_from_axes(axes_rad)
    if backlash_rad > 0:
        tau = drive_torques_Nmm(robot, q, wrench_world)
        q_true = q_true + lost_motion_q_rad(tau, backlash_rad)
    p_true = kin_robot.fk_batch(q_true)[:, :3, 3]
    e = (p_true - p_model) @ np.asarray(base_T_workpiece, float)[:3, :3]
    if np.any(cutting):
        e = e - e[cutting].mean(axis=0)
    return e


def model_error_trial(toolpath, comp_arrays: dict, placement, robot: RobotModel,
                      coefficients: CuttingCoefficients, k: int, *, seed: int = 0,
                      error: ModelError = ModelError(), level: float = 1.0,
                      options=None, model_pass: bool = False) -> Trial:
    """Trial ``k`` at ``level``: the ideal and the compensated program machined by one true
    robot and material (module doc); seeded by (seed, k) and the level. ``model_pass``:
    see :func:`robomill.simulate.validation.robustness_trial` (used when the error is
    zero: the true robot and material are the model)."""
    from .simulation import SimulationOptions
    opts = options if options is not None else SimulationOptions()
    err = error.scaled(level)
    rng = trial_rng(seed, k) if level == 1.0 else np.random.default_rng(
        [int(seed), int(k), int(round(level * 1000))])
    dyn_robot, kin_robot = true_robots(robot, rng, err)
    true_coeffs = perturbed_coefficients(coefficients, rng, err.coefficient_rel)
    ideal_p = np.asarray(comp_arrays["tcp_ideal_mm"], dtype=np.float64)
    axis = np.asarray(comp_arrays["tool_axis"], dtype=np.float64)
    line = np.asarray(comp_arrays["line"])
    force = np.asarray(comp_arrays["force_mean_N"], dtype=np.float64)
    runs = cut_runs(comp_arrays["kind"], force, line)
    cutting = np.zeros(len(ideal_p), bool)
    for r in runs:
        cutting[r] = True
    W = np.asarray(comp_arrays["world_T_workpiece"], dtype=np.float64)
    moment = np.asarray(comp_arrays.get("moment_mean_Nmm", np.zeros_like(force)), float)
    wrench = np.concatenate([force @ W[:3, :3].T, moment @ W[:3, :3].T], axis=1)
    e_geo = geometric_error_mm(robot, kin_robot, np.radians(comp_arrays["axes_deg"]), W,
                               wrench, math.radians(err.backlash_deg), cutting)
    exact = model_pass and all(v == 0 for v in err.to_dict().values())
    e_unc, e_comp = machine(toolpath, comp_arrays, placement, dyn_robot, true_coeffs, opts,
                            first_deflection=comp_arrays["deflection_mm"] if exact else None)
    ks = np.array(dyn_robot.stiffness_Nmm_per_rad) / np.array(robot.stiffness_Nmm_per_rad)
    return Trial(int(k), (float(ks.min()), float(ks.max())),
                 tuple(float(a / b) if b else 1.0 for a, b in
                       zip(true_coeffs.as_array(), coefficients.as_array())),
                 tuple(cut_errors(e_unc + e_geo, ideal_p, axis, runs, line)),
                 tuple(cut_errors(e_comp + e_geo, ideal_p, axis, runs, line)), float(level))


def gain_curve(rows: list[tuple[float, list[Trial]]]) -> list[dict]:
    """Per level: :func:`robomill.simulate.validation.summarise` of its trials (each cut's
    max error without and with compensation and the gain, min / median / max over the
    trials), with the level."""
    return [{"level": float(level), **summarise(trials)} for level, trials in rows]
