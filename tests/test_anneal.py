import math

import numpy as np

from robomill.place.anneal import anneal


def test_finds_constrained_minimum_of_a_known_problem():
    # minimise (x-3)^2 + (y+1)^2 subject to x + y >= 4 on [-10, 10]^2: the optimum is the
    # projection of (3, -1) onto x + y = 4, i.e. (4, 0), objective 2.
    def ev(v):
        x, y = v
        return (x - 3) ** 2 + (y + 1) ** 2, max(0.0, 4 - (x + y))

    r = anneal(ev, [-10, -10], [10, 10], seed=1, starts=4, iterations=1500)
    assert r.best.feasible
    assert r.best.objective < 2.0 + 0.02
    assert np.allclose(r.best.v, (4, 0), atol=0.15)


def test_periodic_variable_and_multimodal():
    # Rastrigin-like in an angle: minimum at gamma = -170 deg, reached across the wrap
    def ev(v):
        g = math.radians(v[0])
        return 1 - math.cos(g + math.radians(170)) + 0.3 * (1 - math.cos(5 * g)), 0.0

    r = anneal(ev, [-180], [180], periodic=[True], seed=3, starts=6, iterations=800)
    f_min = min(ev([x])[0] for x in np.linspace(-180, 180, 36001))
    assert r.best.objective <= f_min + 1e-3


def test_same_seed_same_result_and_infeasible_reported():
    def ev(v):
        return float(np.sum(v ** 2)), 1.0 + float(np.sum(v))  # never feasible on [0, 1]^2

    a = anneal(ev, [0, 0], [1, 1], seed=5, starts=3, iterations=100)
    b = anneal(ev, [0, 0], [1, 1], seed=5, starts=3, iterations=100)
    assert a == b
    assert not a.best.feasible and math.isinf(a.best.objective)
    assert a.best.violation < 1.05  # it still minimised the violation towards (0, 0)


def test_projection_wraps_periodic_and_clips_the_others_bit_for_bit():
    """The projector against its obvious form (the boolean-mask code it replaced): the
    same bits, so the annealing's trajectory cannot change."""
    from robomill.place.anneal import _projector
    rng = np.random.default_rng(3)
    lo = np.array([-1000.0, 200.0, 0.0, -np.pi, -np.pi, 5.0])
    hi = np.array([1500.0, 900.0, 0.0, np.pi, np.pi, 5.0])
    per = np.array([False, False, False, True, True, True])
    span = hi - lo
    project = _projector(lo, hi, per)
    for _ in range(2000):
        v = lo + (rng.random(6) * 3.0 - 1.0) * np.maximum(span, 1.0)
        w = v.copy()
        w[per] = lo[per] + np.mod(w[per] - lo[per], np.where(span[per] > 0, span[per], 1.0))
        w[~per] = np.clip(w[~per], lo[~per], hi[~per])
        assert project(v).tobytes() == w.tobytes()
