"""Constrained simulated annealing with several random starts (placement's optimiser).

The problem: minimise ``f(v)`` over a box ``lo <= v <= hi`` subject to ``g(v) <= 0``,
where the caller's ``evaluate(v) -> (f, violation)`` returns the objective and a
non-negative measure of how far ``v`` is from feasible (0 when feasible). Periodic
variables (angles) wrap instead of being clipped.

Each start anneals the energy ``E = f`` (feasible) or ``E = penalty + violation``
(infeasible, ``penalty`` larger than any feasible objective), so a feasible point always
beats an infeasible one and the search is drawn towards feasibility first. Moves are
Gaussian steps whose scale adapts to keep about 40 % acceptance; the temperature starts
where a typical uphill move is accepted with probability 1/2 and falls geometrically.
Randomness comes only from ``numpy.random.default_rng(seed)``: the same seed gives the
same result.

``polish > 0`` ends each start with a deterministic compass search from its best point
(steps of 5 % of the span along each variable, halved when no step improves the energy,
at most ``polish`` evaluations): annealing finds the basin, the compass search its floor.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StartResult:
    start: int
    v0: tuple[float, ...]
    v: tuple[float, ...]
    objective: float
    violation: float
    evaluations: int

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0

    def to_dict(self) -> dict:
        return {"start": self.start, "v0": list(self.v0), "v": list(self.v),
                "objective": self.objective if math.isfinite(self.objective) else None,
                "violation": self.violation, "feasible": self.feasible,
                "evaluations": self.evaluations}


@dataclass(frozen=True)
class AnnealResult:
    best: StartResult
    starts: tuple[StartResult, ...]

    @property
    def evaluations(self) -> int:
        return sum(s.evaluations for s in self.starts)


def _projector(lo: np.ndarray, hi: np.ndarray, per: np.ndarray):
    """v -> v inside the box: periodic variables wrapped, the others clipped (the index
    arrays and bounds of each kind taken once: a step of the annealing projects once)."""
    span = hi - lo
    ip, inp = np.flatnonzero(per), np.flatnonzero(~per)
    lo_p, lo_n, hi_n = lo[ip], lo[inp], hi[inp]
    span_p = np.where(span[ip] > 0, span[ip], 1.0)

    def project(v: np.ndarray) -> np.ndarray:
        w = v.copy()
        w[ip] = lo_p + np.mod(v[ip] - lo_p, span_p)
        w[inp] = np.clip(v[inp], lo_n, hi_n)
        return w

    return project


def _energy(evaluate, penalty: float):
    """v -> (energy, objective, violation): the objective where feasible, else the penalty
    plus the violation (a non-finite objective counts as infeasible)."""

    def energy(v: np.ndarray) -> tuple[float, float, float]:
        f, viol = evaluate(v)
        viol = float(max(viol, 0.0))
        if not math.isfinite(f):
            viol = max(viol, 1.0)
        return (float(f) if viol == 0.0 else penalty + viol), float(f), viol

    return energy


def anneal(evaluate: Callable[[np.ndarray], tuple[float, float]], lo: np.ndarray,
           hi: np.ndarray, *, periodic: np.ndarray | None = None, seed: int = 0,
           starts: int = 8, iterations: int = 600, penalty: float = 1e6,
           initial: list[np.ndarray] | None = None, t_final_ratio: float = 1e-3,
           polish: int = 0) -> AnnealResult:
    """Minimise with ``starts`` independent annealing runs of ``iterations`` evaluations
    each (plus up to ``polish`` evaluations of compass search). ``initial`` adds fixed
    starting points (used before random ones)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    d = len(lo)
    if np.any(hi < lo):
        raise ValueError("bounds: hi < lo")
    per = np.zeros(d, bool) if periodic is None else np.asarray(periodic, bool)
    span = hi - lo
    rng = np.random.default_rng(seed)

    project = _projector(lo, hi, per)
    energy = _energy(evaluate, penalty)

    results = []
    seeds = list(initial or [])
    for s in range(starts):
        v = (np.asarray(seeds[s], dtype=np.float64) if s < len(seeds)
             else lo + rng.random(d) * span)
        v = project(v)
        v0 = v.copy()
        e, f, viol = energy(v)
        best = (e, f, viol, v.copy())
        n_eval = 1
        # temperature scale from a few probe moves
        scale = 0.1 * span
        probes = []
        for _ in range(min(10, max(2, iterations // 20))):
            w = project(v + rng.normal(size=d) * scale)
            ew, fw, vw = energy(w)
            n_eval += 1
            probes.append(abs(ew - e))
            if ew < best[0]:
                best = (ew, fw, vw, w.copy())
        dE = float(np.median([p for p in probes if p > 0] or [1.0]))
        t0 = dE / math.log(2.0)
        remaining = max(1, iterations - n_eval)
        alpha = t_final_ratio ** (1.0 / remaining)
        t = t0
        accepted = 0
        for it in range(remaining):
            w = project(v + rng.normal(size=d) * scale)
            ew, fw, vw = energy(w)
            n_eval += 1
            if ew <= e or rng.random() < math.exp(-(ew - e) / max(t, 1e-300)):
                v, e, f, viol = w, ew, fw, vw
                accepted += 1
                if e < best[0]:
                    best = (e, f, viol, v.copy())
            t *= alpha
            if (it + 1) % 20 == 0:
                rate = accepted / 20.0
                scale = scale * (1.3 if rate > 0.4 else 0.7)
                scale = np.clip(scale, 1e-6 * np.maximum(span, 1e-9), span)
                accepted = 0
        if polish > 0:
            best, n_pol = _compass(energy, project, best, span, polish)
            n_eval += n_pol
        e, f, viol, v = best
        results.append(StartResult(s, tuple(v0.tolist()), tuple(v.tolist()),
                                   f if viol == 0.0 else math.inf, viol, n_eval))
    best_r = min(results, key=lambda r: (r.violation > 0, r.violation, r.objective))
    return AnnealResult(best_r, tuple(results))


def _compass(energy: Callable, project: Callable, best: tuple, span: np.ndarray,
             budget: int) -> tuple[tuple, int]:
    """Compass search from ``best = (e, f, viol, v)``; returns the improved best and the
    evaluations used."""
    e, f, viol, v = best
    step = 0.05 * span
    active = span > 0
    n = 0
    while n < budget and np.any(step[active] > 1e-6 * span[active]):
        improved = False
        for i in np.nonzero(active)[0]:
            for sgn in (1.0, -1.0):
                if n >= budget:
                    break
                w = v.copy()
                w[i] += sgn * step[i]
                w = project(w)
                ew, fw, vw = energy(w)
                n += 1
                if ew < e:
                    e, f, viol, v = ew, fw, vw, w
                    improved = True
                    break
        if not improved:
            step = step * 0.5
    return (e, f, viol, v.copy()), n


def compass(evaluate: Callable[[np.ndarray], tuple[float, float]], v0: np.ndarray,
            lo: np.ndarray, hi: np.ndarray, *, periodic: np.ndarray | None = None,
            budget: int = 200, penalty: float = 1e6, start: int = 0) -> StartResult:
    """The compass search of :func:`anneal`'s polish alone, from ``v0`` (deterministic)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    per = np.zeros(len(lo), bool) if periodic is None else np.asarray(periodic, bool)
    span = hi - lo

    project = _projector(lo, hi, per)
    energy = _energy(evaluate, penalty)

    v = project(np.asarray(v0, dtype=np.float64))
    e, f, viol = energy(v)
    (e, f, viol, v), n = _compass(energy, project, (e, f, viol, v), span, budget)
    return StartResult(start, tuple(np.asarray(v0, dtype=np.float64).tolist()),
                       tuple(v.tolist()), f if viol == 0.0 else math.inf, viol, n + 1)
