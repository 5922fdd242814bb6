"""The slow reference of the simulation's dynamics: Pinocchio's forward dynamics (ABA) of the
full model (6 actuated axes + 24 elastic rotations), stepped in Python.

The actuated axes follow the path: q(t) is the piecewise-linear interpolation of the IK
solutions at the samples (q̇ its slope, q̈ = 0), imposed exactly: with a0 = ABA(x, v, τ) for
τ = −K e − D ė + Jᵀ w on the elastic coordinates and 0 on the axes, the axis torques that
give the prescribed q̈ are τ_q = G⁻¹ (q̈ − a0_q), G = (M⁻¹)_qq (Pinocchio's
``computeMinverse``), and ẍ = a0 + (M⁻¹)_{:,q} τ_q. The 24 elastic coordinates are free.
Gravity is off: its static sag is a constant offset of the pose, not a process deflection
(the fast mode linearises without it too). The damping D is the fast mode's modal damping
M_e Φ diag(2 ζ ω) Φᵀ M_e of the modal model in use. Each force time step holds the wrench
(zero-order hold, as the fast mode) and integrates the elastic state with classical RK4
(``substeps`` steps per time step). The TCP displacement is the full model's FK with the
elastic coordinates minus the FK without them (translation, and the rotation vector).
The force model and the coupling are the fast mode's: the regenerative chip with the TCP
displacement of one tooth period earlier and the surface memory (the force kernel's
``segment_surface_kernel`` on the whole segment table, force and moment in one pass, with
this class's own buffers), ``chip="one-period"`` without the memory, or, with
``chip="velocity"``, eq. 9 with the TCP velocity J ẋ of the elastic coordinates.
"""

from __future__ import annotations

import math

import numpy as np

from robomill.cutting import ForceModel, segment_surface_kernel, surface_predecessors
from robomill.process import _evaluate_table
from robomill.robot import mass_matrix
from robomill.rotations import rotation_vector


class ReferenceDynamics:
    def __init__(self, robot, q_samples: np.ndarray, sample_t: np.ndarray, zeta: float,
                 sched, fm: ForceModel, mseg: np.ndarray, coeffs, moments: bool,
                 coupling: bool, chip: str = "regenerative", delay: float = 120.0,
                 substeps: int = 2, h_max: float = math.inf) -> None:
        import pinocchio as pin

        self.pin = pin
        self.robot = robot
        self.model = pin.Model(robot.pin_model)
        self.model.gravity = pin.Motion.Zero()
        self.data = self.model.createData()
        self.iq = np.asarray(robot.q_index)
        self.ie = np.asarray(robot.elastic_index)
        self.K = np.asarray(robot.stiffness_Nmm_per_rad, dtype=np.float64)
        self.sched_q = np.asarray(q_samples)
        ok = np.all(np.isfinite(q_samples), axis=1)
        t = np.asarray(sample_t)[ok]
        qs = np.asarray(q_samples)[ok]
        keep = np.r_[True, np.diff(t) > 0]
        self.t_s, self.q_s = t[keep], qs[keep]
        self.zeta = zeta
        self.sched = sched
        self.fm, self.mseg, self.moments, self.coupling = fm, mseg, moments, coupling
        self.substeps = int(substeps)
        self.e = np.zeros(len(self.ie))
        self.de = np.zeros(len(self.ie))
        self.tv = np.zeros(6)
        self.u = np.zeros(6)
        self.chip, self.delay = chip, float(delay)
        self.hist: list[np.ndarray] = []  # u at every time step since the last entry
        self.phi = 0.0
        self.t_index = 0
        self.cur_model = -1
        self.D = None
        self.block = fm.new_block(1)
        self.mblock = fm.new_block(1)
        # the surface memory (chip="regenerative"): as the fast loop's
        n_seg = len(fm.segments)
        nb = int(math.floor(self.delay)) + 2
        self.pred = surface_predecessors(fm._flute, fm.n_flutes)  # noqa: SLF001
        self.ids = np.arange(n_seg, dtype=np.int64)
        self.h_max = float(h_max)  # the chip cap (the fast loop's: the cutter's radius)
        self.n_capped = np.zeros(1, np.int64)
        self.surf_h = np.zeros((nb, n_seg, 2))
        self.surf_t = np.full((nb, n_seg), -1, np.int64)
        self.stamp = 0
        self.scratch = (np.zeros((1, 3)), np.zeros(1), np.zeros((1, fm.n_flutes, 3)),
                        np.zeros(1), np.zeros((1, 3)))

    # q(t), q̇(t) of the actuated axes
    def _q(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        ts, qs = self.t_s, self.q_s
        if len(ts) == 1:
            return qs[0].copy(), np.zeros(6)
        i = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
        h = ts[i + 1] - ts[i]
        dq = (qs[i + 1] - qs[i]) / h
        return qs[i] + dq * (t - ts[i]), dq

    def _damping(self, k_model: int) -> None:
        if k_model == self.cur_model:
            return
        i = int(self.sched.sample[k_model])
        q = self.sched_q[i]
        M = mass_matrix(self.robot, q)[np.ix_(self.ie, self.ie)]
        from scipy.linalg import eigh
        w2, Phi = eigh(np.diag(self.K), M)
        MP = M @ Phi
        self.D = MP @ np.diag(2.0 * self.zeta * np.sqrt(w2)) @ MP.T
        self.cur_model = k_model

    def _config(self, q, e):
        x = np.zeros(self.model.nq)
        x[self.iq] = q
        x[self.ie] = e
        return x

    def _jac(self, x):
        pin = self.pin
        return np.array(pin.computeFrameJacobian(self.model, self.data, x,
                                                 self.robot.tcp_frame_id,
                                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))

    def _accel(self, t, e, de, wrench):
        pin = self.pin
        q, dq = self._q(t)
        x = self._config(q, e)
        v = np.zeros(self.model.nv)
        v[self.iq] = dq
        v[self.ie] = de
        tau = np.zeros(self.model.nv)
        tau[self.ie] = -self.K * e - self.D @ de
        tau += self._jac(x).T @ wrench
        a0 = np.array(pin.aba(self.model, self.data, x, v, tau))
        Mi = np.array(pin.computeMinverse(self.model, self.data, x))
        Mi = np.triu(Mi) + np.triu(Mi, 1).T
        G = Mi[np.ix_(self.iq, self.iq)]
        tq = np.linalg.solve(G, -a0[self.iq])  # prescribed q̈ = 0
        a = a0 + Mi[:, self.iq] @ tq
        return a[self.ie]

    def _rk4(self, t, h, wrench):
        e, de = self.e, self.de
        f = self._accel
        k1v = de
        k1a = f(t, e, de, wrench)
        k2v = de + 0.5 * h * k1a
        k2a = f(t + 0.5 * h, e + 0.5 * h * k1v, k2v, wrench)
        k3v = de + 0.5 * h * k2a
        k3a = f(t + 0.5 * h, e + 0.5 * h * k2v, k3v, wrench)
        k4v = de + h * k3a
        k4a = f(t + h, e + h * k3v, k4v, wrench)
        self.e = e + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.de = de + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a)

    def _integrate(self, t, dt, wrench):
        n = self.substeps
        h = dt / n
        for i in range(n):
            self._rk4(t + i * h, h, wrench)

    def _tcp(self, t):
        """TCP twist displacement (world) and the TCP velocity of the elastic motion."""
        q, _ = self._q(t)
        F0 = self.robot.fk(q)
        x = self._config(q, self.e)
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, x)
        F = np.array(self.data.oMf[self.robot.tcp_frame_id].homogeneous)
        u = np.r_[F[:3, 3] - F0[:3, 3], rotation_vector(F[:3, :3] @ F0[:3, :3].T)]
        tv = self._jac(x)[:, self.ie] @ self.de
        return u, tv

    def run_chunk(self, maps, k0, n_force, R_wt, R_pt, v_tool, w_tool, dt_chip, dtf_k,
                  model_k, gap, time_s, t_off, out_force, out_moment, out_phi, out_u):
        fm = self.fm
        b, mb = self.block, self.mblock
        for kk in range(maps.shape[0]):
            k = k0 + kk
            self._damping(int(model_k[k]))
            if gap[k] > 0.0 and n_force[k] > 0:
                t_from = time_s[t_off[k]] - gap[k]
                n_gap = max(1, int(math.ceil(gap[k] / max(dtf_k[k], 1e-6))))
                for i in range(n_gap):
                    self._integrate(t_from + i * gap[k] / n_gap, gap[k] / n_gap, np.zeros(6))
                self.u, self.tv = self._tcp(time_s[t_off[k]])
                self.hist = []
            n = int(n_force[k])
            if n == 0:
                continue
            m = np.ascontiguousarray(maps[kk])
            n_rev_s = 1.0 / (dtf_k[k] * fm.steps_per_rev)
            row_any = np.ascontiguousarray(m.any(axis=0))
            s_bins = fm._s_bins(m.shape[1])  # noqa: SLF001
            # the segments that touch a row with material (the surface kernel takes only
            # those, as the fast loop passes them)
            touch = np.array([j0 >= 0 and bool(row_any[j0:min(j1, m.shape[1] - 1) + 1].any())
                              for j0, j1 in s_bins])
            c_seg = np.ascontiguousarray(fm._seg[touch])  # noqa: SLF001
            c_bins = np.ascontiguousarray(s_bins[touch])
            c_flute = np.ascontiguousarray(fm._flute[touch])  # noqa: SLF001
            c_ids = np.ascontiguousarray(self.ids[touch])
            for j in range(n):
                t = int(t_off[k] + j)
                full = False
                if self.coupling and self.chip in ("regenerative", "one-period"):
                    # the fast loop's regenerative chip (see robomill/simulate/_kernels.py)
                    self.hist.append(self.u.copy())
                    nh = len(self.hist) - 1
                    di = int(math.floor(self.delay))
                    fr = self.delay - di
                    full = nh >= (di + 1 if fr > 0 else di)
                    if full:
                        old = (1 - fr) * self.hist[nh - di] + fr * self.hist[nh - di - 1]
                    else:
                        old = self.hist[nh - min(nh, di)]
                    du = (self.u - old) / dt_chip[k]
                    v = v_tool[k] + R_wt[k].T @ du[:3]
                    w = w_tool[k] + R_wt[k].T @ du[3:]
                else:
                    v = v_tool[k] + (R_wt[k].T @ self.tv[:3] if self.coupling else 0.0)
                    w = w_tool[k] + (R_wt[k].T @ self.tv[3:] if self.coupling else 0.0)
                if self.coupling and self.chip == "regenerative":
                    f1, tq1, fl1, ph1, m1 = self.scratch
                    nxt = segment_surface_kernel(
                        c_seg, c_bins, c_flute, m, row_any,
                        np.ascontiguousarray(v, dtype=np.float64).reshape(1, 3),
                        np.ascontiguousarray(w, dtype=np.float64).reshape(1, 3), dt_chip[k],
                        self.phi, 2.0 * math.pi / fm.steps_per_rev, fm._coeffs,  # noqa: SLF001
                        fm.h_min_mm, fm.ds_mm, fm._mode, f1, tq1, fl1, ph1, m1,  # noqa: SLF001
                        True, c_ids, self.pred, self.surf_h, self.surf_t, self.stamp,
                        full, self.delay, self.h_max, self.n_capped)
                    F_t = f1[0].copy()
                    M_t = m1[0].copy() if self.moments else np.zeros(3)
                    phi_out = ph1[0]
                else:
                    nxt = fm.evaluate(m, b, v_trans_mm_s=v, n_rev_s=n_rev_s, v_rot_rad_s=w,
                                      phi0_rad=self.phi)
                    F_t = b.force_N[0]
                    M_t = np.zeros(3)
                    if self.moments:
                        _evaluate_table(fm, self.mseg, m, mb, v, w, n_rev_s, self.phi)
                        M_t = mb.force_N[0]
                    phi_out = b.spindle_angle_rad[0]
                self.stamp += 1
                wrench = np.r_[R_wt[k] @ F_t, R_wt[k] @ M_t]
                out_force[t] = R_pt[k] @ F_t
                out_moment[t] = R_pt[k] @ M_t
                out_phi[t] = phi_out
                self._integrate(time_s[t], dtf_k[k], wrench)
                u, self.tv = self._tcp(time_s[t] + dtf_k[k])
                self.u = u
                out_u[t] = u
                self.phi = nxt
