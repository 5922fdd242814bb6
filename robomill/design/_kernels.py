"""numba kernels of the design stage.

Private: ``robomill/design/design.py`` prepares the arrays (contiguous, float64 and
complex128 of the right shapes); the kernels only compute. Each is tested against the
numpy expression it replaces in tests/test_design.py.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def congruence(E, H, out):
    """out[f] = E^T H[f] E for E (m, k) real and H (F, m, m) complex: for each entry the
    sum over a, then b (b innermost) of (E[a, i] H[f, a, b]) E[b, j], the order and the
    products of ``numpy.einsum("ai,fab,bj->fij", E, H, E)``, so the same numbers bit for
    bit, without einsum's generic loop."""
    F = H.shape[0]
    m = E.shape[0]
    k = E.shape[1]
    for f in range(F):
        for i in range(k):
            for j in range(k):
                acc = 0j
                for a in range(m):
                    for b in range(m):
                        acc += (E[a, i] * H[f, a, b]) * E[b, j]
                out[f, i, j] = acc


@njit(cache=True)
def engaged_bins(material, out):
    """out[k, j] = the number of angle bins of map row j that hold material in the
    engagement map k: ``material.sum(axis=1)`` of a (K, n_angle, n_s) bool array (an
    integer count, so exactly numpy's), without numpy's bool-to-int64 buffered reduction."""
    K, na, ns = material.shape
    m8 = material.view(np.uint8)  # branch-free: the rows add up as bytes (vectorised)
    for k in range(K):
        for j in range(ns):
            out[k, j] = 0
        for a in range(na):
            for j in range(ns):
                out[k, j] += m8[k, a, j]
