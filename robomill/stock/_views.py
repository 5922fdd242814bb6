"""Private: what people look at — the top-view height map PNG and the boundary surface of
the material as a triangle mesh / binary STL.

Surface: every face between a material voxel and an air voxel (outside the grid is air),
oriented outwards. A material tile's face that borders a region that is all air is written
as one square; where the neighbouring region is mixed the square is split in four,
recursively, down to single voxel faces. Leaves emit their voxel faces, merged along x into
runs within a leaf row.
"""

from __future__ import annotations

import struct

import numpy as np
from numba import njit

from . import _voxel_kernels as K


@njit(cache=True, inline="always")
def _first(lo, base, shift):
    """First child (of size 1 << shift) of a node at ``base`` that meets [lo, ...)."""
    return (max(lo, base) - base) >> shift


@njit(cache=True, inline="always")
def _stop(hi, base, size, shift):
    """One past the last child of a node at ``base`` of ``size`` voxels meeting [..., hi)."""
    return ((min(hi, base + size) - 1 - base) >> shift) + 1


@njit(cache=True)
def _region_state(root, l1, l2, lf, dims, lo0, lo1, lo2, hi0, hi1, hi2):
    """0: every voxel of [lo, hi) is air; 1: all material; 2: mixed (outside = air)."""
    air = False
    mat = False
    if lo0 < 0 or lo1 < 0 or lo2 < 0 or hi0 > dims[0] or hi1 > dims[1] or hi2 > dims[2]:
        air = True
        lo0, lo1, lo2 = max(lo0, 0), max(lo1, 0), max(lo2, 0)
        hi0, hi1, hi2 = min(hi0, dims[0]), min(hi1, dims[1]), min(hi2, dims[2])
        if lo0 >= hi0 or lo1 >= hi1 or lo2 >= hi2:
            return 0
    for a in range(lo0 >> K.LOG1, ((hi0 - 1) >> K.LOG1) + 1):
        for b in range(lo1 >> K.LOG1, ((hi1 - 1) >> K.LOG1) + 1):
            for c in range(lo2 >> K.LOG1, ((hi2 - 1) >> K.LOG1) + 1):
                c1 = root[a, b, c]
                if c1 < 0:
                    if c1 == K.MAT:
                        mat = True
                    else:
                        air = True
                    if air and mat:
                        return 2
                    continue
                b0, b1, b2 = a << K.LOG1, b << K.LOG1, c << K.LOG1
                for x in range(_first(lo0, b0, K.LOG2), _stop(hi0, b0, 4096, K.LOG2)):
                    for y in range(_first(lo1, b1, K.LOG2), _stop(hi1, b1, 4096, K.LOG2)):
                        for z in range(_first(lo2, b2, K.LOG2), _stop(hi2, b2, 4096, K.LOG2)):
                            c2 = l1[c1, (x * K.N1 + y) * K.N1 + z]
                            if c2 < 0:
                                if c2 == K.MAT:
                                    mat = True
                                else:
                                    air = True
                                if air and mat:
                                    return 2
                                continue
                            p0, p1, p2 = b0 + (x << K.LOG2), b1 + (y << K.LOG2), b2 + (z << K.LOG2)
                            u0, u1 = _first(lo0, p0, K.LOG3), _stop(hi0, p0, 128, K.LOG3)
                            v0, v1 = _first(lo1, p1, K.LOG3), _stop(hi1, p1, 128, K.LOG3)
                            w0, w1 = _first(lo2, p2, K.LOG3), _stop(hi2, p2, 128, K.LOG3)
                            for u in range(u0, u1):
                                for v in range(v0, v1):
                                    for w in range(w0, w1):
                                        c3 = l2[c2, (u * K.N2 + v) * K.N2 + w]
                                        if c3 < 0:
                                            if c3 == K.MAT:
                                                mat = True
                                            else:
                                                air = True
                                            if air and mat:
                                                return 2
                                            continue
                                        q0 = p0 + (u << K.LOG3)
                                        q1 = p1 + (v << K.LOG3)
                                        q2 = p2 + (w << K.LOG3)
                                        for kk in range(max(lo2, q2), min(hi2, q2 + 8)):
                                            word = lf[c3, kk & 7]
                                            for jj in range(max(lo1, q1), min(hi1, q1 + 8)):
                                                for ii in range(max(lo0, q0), min(hi0, q0 + 8)):
                                                    sh = np.uint64(((jj & 7) << 3) | (ii & 7))
                                                    if (word >> sh) & np.uint64(1) != 0:
                                                        mat = True
                                                    else:
                                                        air = True
                                                    if air and mat:
                                                        return 2
    if mat and not air:
        return 1
    return 0 if not mat else 2


@njit(cache=True)
def _tile_faces(root, l1, l2, lf, dims, lo0, lo1, lo2, size, quads, nq, stack):
    """Faces of the material tile [lo, lo+size)^3 (clipped to the grid) that border air.
    Quads: rows (axis, sign, i, j, k, du, dv): the face lies in the plane ``coord[axis] =
    k-ish`` (see _emit); returns the new count, or -1 when ``quads`` is full."""
    e0 = min(size, dims[0] - lo0)
    e1 = min(size, dims[1] - lo1)
    e2 = min(size, dims[2] - lo2)
    lo = (lo0, lo1, lo2)
    ext = (e0, e1, e2)
    r_lo = np.empty(3, np.int64)
    r_hi = np.empty(3, np.int64)
    for axis in range(3):
        u_ax = (axis + 1) % 3
        v_ax = (axis + 2) % 3
        for sgn in (-1, 1):
            plane = lo[axis] - 1 if sgn < 0 else lo[axis] + ext[axis]
            # squares on the face, in (u, v): start with the whole face
            top = 0
            stack[top, 0], stack[top, 1] = lo[u_ax], lo[v_ax]
            stack[top, 2], stack[top, 3] = ext[u_ax], ext[v_ax]
            top = 1
            while top > 0:
                top -= 1
                u0, v0, du, dv = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3]
                r_lo[axis], r_hi[axis] = plane, plane + 1
                r_lo[u_ax], r_hi[u_ax] = u0, u0 + du
                r_lo[v_ax], r_hi[v_ax] = v0, v0 + dv
                st = _region_state(root, l1, l2, lf, dims, r_lo[0], r_lo[1], r_lo[2],
                                   r_hi[0], r_hi[1], r_hi[2])
                if st == 1:
                    continue
                if st == 0:
                    if nq >= quads.shape[0]:
                        return -1
                    quads[nq, 0], quads[nq, 1] = axis, sgn
                    quads[nq, 2] = lo[axis] if sgn < 0 else lo[axis] + ext[axis]
                    quads[nq, 3], quads[nq, 4] = u0, v0
                    quads[nq, 5], quads[nq, 6] = du, dv
                    nq += 1
                    continue
                hu = max(du // 2, 1)
                hv = max(dv // 2, 1)
                for a in range(2):
                    for b in range(2):
                        su = u0 + a * hu
                        sv = v0 + b * hv
                        lu = hu if a == 0 else du - hu
                        lv = hv if b == 0 else dv - hv
                        if lu > 0 and lv > 0:
                            stack[top, 0], stack[top, 1] = su, sv
                            stack[top, 2], stack[top, 3] = lu, lv
                            top += 1
    return nq


@njit(cache=True)
def surface_quads(root, l1, l2, lf, dims, quads, start_n):
    """All boundary quads; returns the count, or -1 when ``quads`` is too small."""
    nq = start_n
    stack = np.empty((4096, 4), np.int64)
    for a in range(root.shape[0]):
        for b in range(root.shape[1]):
            for c in range(root.shape[2]):
                c1 = root[a, b, c]
                b0, b1, b2 = a << K.LOG1, b << K.LOG1, c << K.LOG1
                if c1 == K.AIR:
                    continue
                if c1 == K.MAT:
                    nq = _tile_faces(root, l1, l2, lf, dims, b0, b1, b2, 1 << K.LOG1, quads, nq,
                                     stack)
                    if nq < 0:
                        return -1
                    continue
                for x in range(K.N1):
                    for y in range(K.N1):
                        for z in range(K.N1):
                            c2 = l1[c1, (x * K.N1 + y) * K.N1 + z]
                            p0, p1, p2 = b0 + (x << K.LOG2), b1 + (y << K.LOG2), b2 + (z << K.LOG2)
                            if (c2 == K.AIR or p0 >= dims[0] or p1 >= dims[1]
                                    or p2 >= dims[2]):
                                continue
                            if c2 == K.MAT:
                                nq = _tile_faces(root, l1, l2, lf, dims, p0, p1, p2, 1 << K.LOG2,
                                                 quads, nq, stack)
                                if nq < 0:
                                    return -1
                                continue
                            for u in range(K.N2):
                                for v in range(K.N2):
                                    for w in range(K.N2):
                                        c3 = l2[c2, (u * K.N2 + v) * K.N2 + w]
                                        q0 = p0 + (u << K.LOG3)
                                        q1 = p1 + (v << K.LOG3)
                                        q2 = p2 + (w << K.LOG3)
                                        if (c3 == K.AIR or q0 >= dims[0] or q1 >= dims[1]
                                                or q2 >= dims[2]):
                                            continue
                                        if c3 == K.MAT:
                                            nq = _tile_faces(root, l1, l2, lf, dims, q0, q1, q2, 8,
                                                             quads, nq, stack)
                                            if nq < 0:
                                                return -1
                                            continue
                                        nq = _leaf_faces(root, l1, l2, lf, dims, c3, q0, q1, q2,
                                                         quads, nq)
                                        if nq < 0:
                                            return -1
    return nq


@njit(cache=True)
def _leaf_faces(root, l1, l2, lf, dims, il, q0, q1, q2, quads, nq):
    for kk in range(8):
        word = lf[il, kk]
        if word == np.uint64(0):
            continue
        k = q2 + kk
        for jj in range(8):
            j = q1 + jj
            for axis in range(3):
                for sgn in (-1, 1):
                    run0 = -1
                    for ii in range(9):
                        face = False
                        if ii < 8:
                            i = q0 + ii
                            if (word >> np.uint64(jj * 8 + ii)) & np.uint64(1) != np.uint64(0):
                                ni, nj, nk = i, j, k
                                if axis == 0:
                                    ni += sgn
                                elif axis == 1:
                                    nj += sgn
                                else:
                                    nk += sgn
                                face = not K.lookup(root, l1, l2, lf, dims, ni, nj, nk)
                        if face and axis != 0:
                            if run0 < 0:
                                run0 = ii
                            continue
                        if face:  # x faces are not merged along x
                            if nq >= quads.shape[0]:
                                return -1
                            quads[nq, 0], quads[nq, 1] = 0, sgn
                            quads[nq, 2] = i if sgn < 0 else i + 1
                            quads[nq, 3], quads[nq, 4], quads[nq, 5], quads[nq, 6] = j, k, 1, 1
                            nq += 1
                            continue
                        if run0 >= 0:
                            if nq >= quads.shape[0]:
                                return -1
                            # a run along x of length ii - run0 on a y or z face
                            quads[nq, 0], quads[nq, 1] = axis, sgn
                            if axis == 1:
                                quads[nq, 2] = j if sgn < 0 else j + 1
                                # (u, v) = (z, x) for axis 1
                                quads[nq, 3], quads[nq, 4] = k, q0 + run0
                                quads[nq, 5], quads[nq, 6] = 1, ii - run0
                            else:
                                quads[nq, 2] = k if sgn < 0 else k + 1
                                # (u, v) = (x, y) for axis 2
                                quads[nq, 3], quads[nq, 4] = q0 + run0, j
                                quads[nq, 5], quads[nq, 6] = ii - run0, 1
                            nq += 1
                            run0 = -1
    return nq


def surface_mesh(grid):
    quads = np.empty((1 << 16, 7), dtype=np.int64)
    while True:
        n = surface_quads(grid.root, grid.l1, grid.l2, grid.lf, grid.dims, quads, 0)
        if n >= 0:
            break
        quads = np.empty((2 * len(quads), 7), dtype=np.int64)
    q = quads[:n]
    h = grid.voxel_mm
    axis, sgn = q[:, 0], q[:, 1]
    corners = np.zeros((n, 4, 3))
    for ax in range(3):
        m = axis == ax
        u_ax, v_ax = (ax + 1) % 3, (ax + 2) % 3
        qq = q[m]
        base = np.zeros((len(qq), 3))
        base[:, ax] = qq[:, 2]
        base[:, u_ax] = qq[:, 3]
        base[:, v_ax] = qq[:, 4]
        du = np.zeros((len(qq), 3))
        dv = np.zeros((len(qq), 3))
        du[:, u_ax] = qq[:, 5]
        dv[:, v_ax] = qq[:, 6]
        # (u, v, axis) is right-handed: u x v = +axis; for sign -1 reverse the order
        c = np.stack([base, base + du, base + du + dv, base + dv], axis=1)
        neg = qq[:, 1] < 0
        c[neg] = c[neg][:, ::-1]
        corners[m] = c
    verts = grid.origin_mm + corners.reshape(-1, 3) * h
    idx = np.arange(4 * n).reshape(n, 4)
    tris = np.concatenate([idx[:, [0, 1, 2]], idx[:, [0, 2, 3]]], axis=0)
    del sgn
    return verts, tris


def write_binary_stl(path, verts: np.ndarray, tris: np.ndarray) -> None:
    """:func:`binary_stl_bytes` written atomically (robomill.artefacts)."""
    from robomill.artefacts import atomic_write_bytes

    atomic_write_bytes(path, binary_stl_bytes(verts, tris))


def binary_stl_bytes(verts: np.ndarray, tris: np.ndarray) -> bytes:
    """Binary STL (little endian): 80-byte header, count, then per triangle the normal, three
    vertices (float32) and a zero attribute word."""
    v = verts[tris]
    nrm = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = nrm
    rec["v"] = v
    return (b"robomill voxel stock surface".ljust(80, b" ") + struct.pack("<I", len(tris))
            + rec.tobytes())


def write_height_png(grid, path, pixel_mm=None, title=None) -> None:
    """:func:`height_png_bytes` written atomically (robomill.artefacts)."""
    from robomill.artefacts import atomic_write_bytes

    atomic_write_bytes(path, height_png_bytes(grid, pixel_mm, title))


PNG_MAX_PIXELS = 1000
"""Pixels of the height map along the stock's longer side in the PNG, at most."""


def height_png_bytes(grid, pixel_mm=None, title=None) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    # at most PNG_MAX_PIXELS a side: the axes are ~650 px wide, so the figure shows all
    # the map has (a 300 mm stock at 0.1 mm voxels was a 3000 x 2000 map: 200 MB to draw)
    z, xs, ys = grid.height_map(pixel_mm, max_pixels=PNG_MAX_PIXELS)
    fig = Figure(figsize=(7, 6), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    dx = xs[1] - xs[0] if len(xs) > 1 else grid.voxel_mm
    dy = ys[1] - ys[0] if len(ys) > 1 else grid.voxel_mm
    im = ax.imshow(z, origin="lower", interpolation="nearest", cmap="viridis",
                   extent=(xs[0] - dx / 2, xs[-1] + dx / 2, ys[0] - dy / 2, ys[-1] + dy / 2))
    fig.colorbar(im, ax=ax, label="top of material z (mm)")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    ax.set_title(title or "machined stock, top view")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
