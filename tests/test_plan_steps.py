"""plan_steps (whole arrays) against a loop over the moves, _plan_steps_loop below (the
slow, obvious reference): the same volume steps bit for bit (no tolerance: the vectorised form does
the same floating-point operations in the same order; a difference of one ulp in a step's
pose could move the phase of a simulated vibration), on the samples (3-axis slots and
pockets, a five-axis job that turns the axis), on the real files of the corpus, and on
random programs with rapids, tool changes, zero-length and start moves."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import CORPUS
from robomill.apt import read_apt
from robomill.stock.engagement import _STEP_FIELDS, Steps, default_x_ref, plan_steps
from robomill.toolpath import KIND_FEED, KIND_RAPID, KIND_START, Toolpath


def _plan_steps_loop(toolpath: Toolpath, step_mm: float, lever_mm,
                     rapid_mm_min: float = 30000.0, rapid_step_mm: float | None = None, *,
                     whole_translations: bool = False) -> Steps:
    """:func:`plan_steps` as a loop over the moves (its form before issue 15's fourth pass):
    the slow, obvious reference."""
    if not step_mm > 0:
        raise ValueError("volume step must be > 0")
    P, A = toolpath.position_mm, toolpath.tool_axis
    n = len(toolpath)
    lever = np.broadcast_to(np.asarray(lever_mm, dtype=np.float64), (max(len(toolpath.tools), 1),))
    rows = {f: [] for f in _STEP_FIELDS}
    for i in range(1, n):
        if toolpath.kind[i] == KIND_START:
            continue
        p0, p1 = P[i - 1], P[i]
        a0, a1 = A[i - 1] / np.linalg.norm(A[i - 1]), A[i] / np.linalg.norm(A[i])
        ti = int(toolpath.tool_index[i])
        lev = float(lever[ti]) if ti >= 0 else float(lever[0])
        L = float(np.linalg.norm(p1 - p0))
        th = float(math.acos(min(1.0, max(-1.0, float(np.dot(a0, a1))))))
        disp = max(L, th * lev)
        if disp <= 1e-12:
            continue
        rapid = toolpath.kind[i] == KIND_RAPID or not np.isfinite(toolpath.feed_mm_min[i])
        st = step_mm
        if whole_translations and th <= 1e-12:
            st = math.inf
        elif rapid:
            st = rapid_step_mm if rapid_step_mm is not None else (step_mm if th > 1e-12
                                                                  else math.inf)
        m = max(1, int(math.ceil(disp / st - 1e-9))) if math.isfinite(st) else 1
        t = np.arange(m + 1) / m
        pos = p0 + t[:, None] * (p1 - p0)
        if th > 1e-12:
            s = math.sin(th)
            ax = (np.sin((1 - t) * th)[:, None] * a0 + np.sin(t * th)[:, None] * a1) / s
            rot = np.cross(a0, a1)
            rot = rot / np.linalg.norm(rot) if np.linalg.norm(rot) > 1e-15 else np.zeros(3)
        else:
            ax = np.repeat(a0[None, :], m + 1, axis=0)
            rot = np.zeros(3)
        speed = (rapid_mm_min if rapid else float(toolpath.feed_mm_min[i])) / 60.0
        dur = disp / speed
        rows["c0"].append(pos[:-1])
        rows["c1"].append(pos[1:])
        rows["axis0"].append(ax[:-1])
        rows["axis1"].append(ax[1:])
        rows["velocity_mm_s"].append(np.repeat(((p1 - p0) / dur)[None, :], m, axis=0))
        rows["omega_rad_s"].append(np.repeat((rot * th / dur)[None, :], m, axis=0))
        rows["dt_s"].append(np.full(m, dur / m))
        rows["move"].append(np.full(m, i, dtype=np.int64))
        rows["feed"].append(np.full(m, not rapid))
        rows["tool_index"].append(np.full(m, ti, dtype=np.int64))
    if not rows["c0"]:
        e3 = np.zeros((0, 3))
        return Steps(e3, e3, e3, e3, e3, e3, e3, np.zeros(0), np.zeros(0, np.int64),
                     np.zeros(0, bool), np.zeros(0, np.int64))
    out = {f: np.ascontiguousarray(np.concatenate(rows[f])) for f in rows if f != "x_ref"}
    out["x_ref"] = np.ascontiguousarray(default_x_ref(out["axis1"]))
    return Steps(**out)


SAMPLES = Path(__file__).resolve().parent.parent / "samples" / "apt"


def _same(tp, *args, **kw):
    a, b = plan_steps(tp, *args, **kw), _plan_steps_loop(tp, *args, **kw)
    assert len(a) == len(b)
    for f in _STEP_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert np.array_equal(x, y), f
    return len(a)


def _variants(tp, levers):
    n = 0
    for kw in ({}, {"whole_translations": True}, {"rapid_step_mm": 2.0}):
        n += _same(tp, 0.05, levers, 30000.0, **kw)
    return n


@pytest.mark.parametrize("name", ["stairway.apt", "pocket.apt", "fiveaxis.apt"])
def test_the_samples_steps_are_the_loops(name):
    tp = read_apt(SAMPLES / name)
    assert _variants(tp, [30.0] * max(len(tp.tools), 1)) > 1000


def test_the_corpus_steps_are_the_loops():
    files = sorted(p for p in CORPUS.glob("*") if p.suffix.lower() in (".apt", ".cls")) \
        if CORPUS.is_dir() else []
    if not files:
        pytest.skip(f"APT corpus folder {CORPUS} is absent")
    tried = 0
    for p in files:  # the files of up to 1 000 moves (the loop reference is slow)
        tp = read_apt(p)
        if len(tp) > 1000:
            continue
        _variants(tp, [25.0 + i for i in range(max(len(tp.tools), 1))])
        tried += 1
    assert tried >= 3


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 40), st.integers(0, 2 ** 31 - 1))
def test_random_programs_steps_are_the_loops(n, seed):
    rng = np.random.default_rng(seed)
    P = np.round(rng.normal(0, 20, (n, 3)), 3)
    P[rng.random(n) < 0.2] = P[0]  # zero-length moves
    A = np.tile([0.0, 0.0, 1.0], (n, 1))
    tilt = rng.random(n) < 0.4
    A[tilt] = rng.normal(0, 0.3, (tilt.sum(), 3)) + [0, 0, 1]
    same = rng.random(n) < 0.3  # an axis repeated (dot of two equal unit vectors)
    A[1:][same[1:]] = A[:-1][same[1:]]
    kind = rng.choice([KIND_FEED, KIND_RAPID, KIND_START], n, p=[0.7, 0.2, 0.1]).astype(np.int8)
    kind[0] = KIND_START
    feed = np.where(kind == KIND_FEED, rng.uniform(100, 3000, n), np.nan)
    tool = rng.integers(-1, 1, n).astype(np.int32)  # no tool loaded (-1) or tool 0
    tp = Toolpath(P, A, kind, feed, np.full(n, 5000.0), np.ones(n, np.int8), tool,
                  np.arange(1, n + 1, dtype=np.int32), np.zeros(n, np.int8))
    _variants(tp, [30.0])
