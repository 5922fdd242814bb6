"""The stock as a sparse hierarchical voxel grid, and material removal by tool sweeps.

Voxels are cubes of edge ``voxel_mm`` (0.1 mm by default: 0.001 mm^3, the paper's
resolution). Voxel ``(i, j, k)`` occupies ``origin + [i, i+1) * h`` (per axis) and its centre
is ``origin + (i + 0.5) * h``; a voxel is material or air, decided at its centre. The grid
covers the stock's bounding box (``dims`` voxels); outside it everything is air.

Layout, in the spirit of OpenVDB's 5-4-3 tree (written from scratch for numba; see
``_voxel_kernels.py`` and docs/voxels.md):

- root: a dense table over the grid of cells of 4096^3 voxels (409.6 mm at 0.1 mm),
- level 1 nodes: 32^3 children of 128^3 voxels (12.8 mm), int32 codes,
- level 2 nodes: 16^3 children, each a leaf of 8^3 voxels (0.8 mm), int32 codes,
- leaves: 512-bit masks, 8 uint64 words.

A child that is all material or all air is a tile (code -2 / -1) and is only split when a tool
sweep crosses it; after each sweep a leaf that became empty returns to the pool as an air
tile. Nodes live in flat pools (2-D arrays, one row per node) that grow by doubling, with
free lists, so the numba kernels work on plain arrays. Memory therefore grows with the
machined surface (the leaves straddling it and their level 2 nodes), not with the stock
volume: a 50 m^3 box is a few hundred root cells holding material tiles.

Removal: a sweep moves the tool tip in a straight line from ``c0`` to ``c1`` with the tool
axis held at ``axis``; every voxel whose centre is inside the swept envelope (ToolShape:
cutting part and shank) becomes air. The envelope is a union of convex pieces (cylinders,
the ball, the bull-nose corner torus) whose sweeps are tested exactly. A 5-axis move is cut
into steps short enough that no point of the cutting part moves more than the step length
(see ``engagement.plan_steps``); within a step the axis is held at the step's end value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robomill.cutting import ToolShape
from robomill.errors import InputError
from robomill.toolpath import Stock, StockBox, StockStl

from . import _voxel_kernels as K

DEFAULT_VOXEL_MM = 0.1
HEIGHT_BLOCK = 1 << 18
"""Pixels per block of :meth:`VoxelGrid.height_map` (its temporaries are this size)."""
_ROOT_VOXELS = 1 << K.LOG1


def tool_pieces(shape: ToolShape) -> np.ndarray:
    """The tool envelope as convex pieces ``[type, a, b, z0, z1]`` (see _voxel_kernels)."""
    R, r = shape.radius_mm, shape.corner_radius_mm
    Lf = shape.flute_length_mm
    rows = []
    if r <= 0.0:
        rows.append([0.0, R, 0.0, 0.0, Lf])
    elif r >= R - 1e-12:
        if Lf >= 2.0 * R:  # the upper half of the ball is inside the cylinder above it
            rows.append([1.0, R, 0.0, R, 0.0])
        else:  # only the lower half: a torus piece with a disc of radius 0
            rows.append([2.0, 0.0, R, R, 0.0])
        rows.append([0.0, R, 0.0, R, Lf])
    else:
        rows.append([2.0, R - r, r, r, 0.0])
        rows.append([0.0, R, 0.0, r, Lf])
    if shape.shank_length_mm > 0:
        rows.append([0.0, shape.shank_radius_mm, 0.0, Lf, Lf + shape.shank_length_mm])
    return np.ascontiguousarray(rows, dtype=np.float64)


@dataclass(frozen=True)
class VolumeStats:
    initial_mm3: float
    removed_mm3: float
    remaining_mm3: float

    def to_dict(self) -> dict:
        return {"initial_mm3": self.initial_mm3, "removed_mm3": self.removed_mm3,
                "remaining_mm3": self.remaining_mm3}


class VoxelGrid:
    """A sparse voxel stock. Build it with :meth:`from_boxes`, :meth:`from_stl` or
    :meth:`from_stock`; cut it with :meth:`remove_sweeps`. See the module docstring."""

    def __init__(self, lo_mm, dims, voxel_mm: float = DEFAULT_VOXEL_MM) -> None:
        h = float(voxel_mm)
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"voxel edge {voxel_mm} mm must be > 0")
        self.voxel_mm = h
        self.origin_mm = np.asarray(lo_mm, dtype=np.float64).reshape(3).copy()
        self.dims = np.asarray(dims, dtype=np.int64).reshape(3).copy()
        if np.any(self.dims <= 0):
            raise ValueError(f"grid dims {self.dims} must be > 0")
        if np.any(self.dims > (1 << 31) - 1):
            raise ValueError("grid too large for 31-bit voxel indices")
        nroot = (self.dims + _ROOT_VOXELS - 1) // _ROOT_VOXELS
        self.root = np.full(tuple(nroot), K.AIR, dtype=np.int32)
        self.l1 = np.empty((1, K.N1 ** 3), dtype=np.int32)
        self.l2 = np.empty((4, K.N2 ** 3), dtype=np.int32)
        self.lf = np.empty((64, 8), dtype=np.uint64)
        self.fr1 = np.empty(1, dtype=np.int32)
        self.fr2 = np.empty(4, dtype=np.int32)
        self.frl = np.empty(64, dtype=np.int32)
        self.meta = np.zeros(6, dtype=np.int64)
        self.initial_voxels = 0
        self.removed_voxels = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_boxes(cls, boxes, voxel_mm: float = DEFAULT_VOXEL_MM) -> "VoxelGrid":
        """The union of axis-aligned boxes ``[(min_xyz, max_xyz), ...]`` (mm): a voxel is
        material when its centre c satisfies min <= c < max for one box."""
        b = np.asarray([[*lo, *hi] for lo, hi in boxes], dtype=np.float64).reshape(-1, 6)
        if len(b) == 0:
            raise ValueError("no stock boxes")
        if not np.all(np.isfinite(b)) or np.any(b[:, 3:] <= b[:, :3]):
            raise ValueError(f"stock boxes must have min < max: {b.tolist()}")
        h = float(voxel_mm)
        lo = b[:, :3].min(axis=0)
        hi = b[:, 3:].max(axis=0)
        dims = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(np.int64), 1)
        g = cls(lo, dims, h)
        # voxel i is inside [m, M) when m <= lo + (i + 0.5) h < M
        ib = np.empty((len(b), 6), dtype=np.int64)
        ib[:, :3] = np.ceil((b[:, :3] - lo) / h - 0.5 - 1e-9)
        ib[:, 3:] = np.ceil((b[:, 3:] - lo) / h - 0.5 - 1e-9)
        ib[:, :3] = np.clip(ib[:, :3], 0, dims)
        ib[:, 3:] = np.clip(ib[:, 3:], 0, dims)
        ib = ib[np.all(ib[:, 3:] > ib[:, :3], axis=1)]
        while True:
            st = K.fill_boxes(g.root, g.l1, g.l2, g.lf, g.meta, g.fr1, g.fr2, g.frl, ib, g.dims)
            if st == K.ST_OK:
                break
            g._grow(st)
        K.prune(g.root, g.l1, g.l2, g.lf, g.meta, g.fr1, g.fr2, g.frl, g.dims)
        g.initial_voxels = g.count_voxels()
        return g

    @classmethod
    def from_stl(cls, path, voxel_mm: float = DEFAULT_VOXEL_MM) -> "VoxelGrid":
        """A closed triangle mesh voxelised by z rays through the voxel column centres
        (parity of crossings). An open, inconsistently wound or unreadable mesh raises
        InputError naming the file."""
        from ._stl import read_closed_mesh, voxelise_into

        h = float(voxel_mm)
        tris = read_closed_mesh(path)
        lo = tris.reshape(-1, 3).min(axis=0)
        hi = tris.reshape(-1, 3).max(axis=0)
        dims = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(np.int64), 1)
        g = cls(lo, dims, h)
        voxelise_into(g, tris)
        K.prune(g.root, g.l1, g.l2, g.lf, g.meta, g.fr1, g.fr2, g.frl, g.dims)
        g.initial_voxels = g.count_voxels()
        return g

    @classmethod
    def from_stock(cls, stock: Stock, base_dir: str | Path | None = None,
                   voxel_mm: float = DEFAULT_VOXEL_MM) -> "VoxelGrid":
        """From the APT stock annotations: all boxes, or one STL mesh (a union of an STL with
        other solids is refused)."""
        boxes = [s for s in stock.solids if isinstance(s, StockBox)]
        stls = [s for s in stock.solids if isinstance(s, StockStl)]
        if stls:
            if len(stls) > 1 or boxes:
                raise InputError("a stock of an STL mesh together with other solids is not "
                                 "supported", line=stls[0].line,
                                 expected="either boxes or a single STL")
            p = Path(stls[0].path)
            if base_dir is not None and not p.is_absolute():
                p = Path(base_dir) / p
            return cls.from_stl(p, voxel_mm)
        if not boxes:
            raise InputError("the stock has no solids")
        return cls.from_boxes([(b.min_mm, b.max_mm) for b in boxes], voxel_mm)

    # ------------------------------------------------------------------ pools
    def _grow(self, status: int) -> None:
        if status == K.ST_NEED_L1:
            self.l1 = _doubled(self.l1)
            self.fr1 = _regrow_stack(self.fr1, len(self.l1), self.meta[K.M_F1])
        elif status == K.ST_NEED_L2:
            self.l2 = _doubled(self.l2)
            self.fr2 = _regrow_stack(self.fr2, len(self.l2), self.meta[K.M_F2])
        elif status == K.ST_NEED_LEAF:
            self.lf = _doubled(self.lf)
            self.frl = _regrow_stack(self.frl, len(self.lf), self.meta[K.M_FL])
        else:  # pragma: no cover - kernels only return the codes above
            raise RuntimeError(f"unknown kernel status {status}")

    @property
    def arrays(self):
        """The kernel arguments (root, l1, l2, lf, meta, fr1, fr2, frl)."""
        return (self.root, self.l1, self.l2, self.lf, self.meta, self.fr1, self.fr2, self.frl)

    def nbytes(self) -> int:
        """Bytes allocated by the tree (pools at their capacity, free stacks, root)."""
        return int(sum(a.nbytes for a in (self.root, self.l1, self.l2, self.lf, self.fr1,
                                          self.fr2, self.frl, self.meta)))

    def node_counts(self) -> dict:
        """Nodes in use per level (allocated minus free)."""
        m = self.meta
        return {"level1": int(m[K.M_N1] - m[K.M_F1]), "level2": int(m[K.M_N2] - m[K.M_F2]),
                "leaves": int(m[K.M_NL] - m[K.M_FL])}

    def prune(self) -> None:
        """Merge leaves and nodes that became all air or all material back into tiles."""
        K.prune(*self.arrays, self.dims)

    # ------------------------------------------------------------------ queries
    @property
    def lo_mm(self) -> np.ndarray:
        return self.origin_mm.copy()

    @property
    def hi_mm(self) -> np.ndarray:
        return self.origin_mm + self.dims * self.voxel_mm

    def count_voxels(self) -> int:
        return int(K.count_material(self.root, self.l1, self.l2, self.lf, self.dims))

    def volume_mm3(self) -> float:
        return self.count_voxels() * self.voxel_mm ** 3

    def stats(self) -> VolumeStats:
        v = self.voxel_mm ** 3
        n = self.count_voxels()
        return VolumeStats(self.initial_voxels * v, (self.initial_voxels - n) * v, n * v)

    def voxel_index(self, points_mm) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
        return np.floor((p - self.origin_mm) / self.voxel_mm).astype(np.int64)

    def is_material(self, points_mm) -> np.ndarray:
        """Whether the voxel holding each point is material (outside the grid: air)."""
        ijk = np.ascontiguousarray(self.voxel_index(points_mm))
        out = np.zeros(len(ijk), dtype=np.bool_)
        K.lookup_many(self.root, self.l1, self.l2, self.lf, self.dims, ijk, out)
        return out

    def to_dense(self, lo_ijk=(0, 0, 0), hi_ijk=None) -> np.ndarray:
        """A dense bool array of voxels ``[lo, hi)`` (for tests and small grids)."""
        lo = np.asarray(lo_ijk, dtype=np.int64)
        hi = self.dims if hi_ijk is None else np.asarray(hi_ijk, dtype=np.int64)
        ax = [np.arange(lo[q], hi[q]) for q in range(3)]
        I, J, Kk = np.meshgrid(*ax, indexing="ij")
        ijk = np.ascontiguousarray(np.stack([I.ravel(), J.ravel(), Kk.ravel()], axis=1))
        out = np.zeros(len(ijk), dtype=np.bool_)
        K.lookup_many(self.root, self.l1, self.l2, self.lf, self.dims, ijk, out)
        return out.reshape(I.shape)

    def voxel_centres(self, axis: int) -> np.ndarray:
        return self.origin_mm[axis] + (np.arange(self.dims[axis]) + 0.5) * self.voxel_mm

    # ------------------------------------------------------------------ removal
    def remove_sweeps(self, shape: ToolShape, c0_mm, c1_mm, axis0, axis1=None) -> np.ndarray:
        """Remove the sweeps of the tool, row by row: tip from ``c0_mm[n]`` to ``c1_mm[n]``
        with the axis held at ``axis1[n]`` (``axis0`` when ``axis1`` is None; otherwise
        ``axis0``, the axis at the start of the step, is only checked). Returns the number of
        voxels each sweep removed."""
        c0 = _rows(c0_mm)
        c1 = _rows(c1_mm)
        a0 = _unit_rows(axis0)
        a1 = a0 if axis1 is None else _unit_rows(axis1)
        n = len(c0)
        if not (len(c1) == len(a0) == len(a1) == n):
            raise ValueError("c0, c1 and the axes must have the same number of rows")
        pieces = tool_pieces(shape)
        zmax = shape.total_length_mm
        rmax = max(shape.radius_mm, shape.shank_radius_mm)
        out = np.zeros(n, dtype=np.int64)
        start = 0
        while True:
            st, start = K.remove_sweeps(*self.arrays, self.dims, self.origin_mm, self.voxel_mm,
                                        pieces, zmax, rmax, c0, c1, a0, a1, start, out)
            if st == K.ST_OK:
                break
            self._grow(st)
        self.removed_voxels += int(out.sum())
        return out

    # ------------------------------------------------------------------ views
    def height_map(self, pixel_mm: float | None = None, max_pixels: int = 2000):
        """Top view: (z_top, x_centres, y_centres); z_top[iy, ix] is the top of the highest
        material voxel of the column under each pixel centre, NaN where there is none.
        ``pixel_mm`` defaults to the voxel edge, coarsened so neither side exceeds
        ``max_pixels``."""
        h = self.voxel_mm
        ext = self.dims[:2] * h
        if pixel_mm is None:
            pixel_mm = max(h, float(ext.max()) / max_pixels)
        nx = max(1, int(round(ext[0] / pixel_mm)))
        ny = max(1, int(round(ext[1] / pixel_mm)))
        xs = self.origin_mm[0] + (np.arange(nx) + 0.5) * ext[0] / nx
        ys = self.origin_mm[1] + (np.arange(ny) + 0.5) * ext[1] / ny
        i = np.floor((xs - self.origin_mm[0]) / h).astype(np.int64)
        j = np.floor((ys - self.origin_mm[1]) / h).astype(np.int64)
        z = np.empty((ny, nx))
        rows = max(1, HEIGHT_BLOCK // nx)  # pixel rows per block: no full-size temporaries
        for r0 in range(0, ny, rows):
            r1 = min(r0 + rows, ny)
            ij = np.empty(((r1 - r0) * nx, 2), dtype=np.int64)
            ij[:, 0] = np.tile(i, r1 - r0)
            ij[:, 1] = np.repeat(j[r0:r1], nx)
            top = np.empty(len(ij), dtype=np.int64)
            K.column_tops(self.root, self.l1, self.l2, self.lf, self.dims, ij, top)
            z[r0:r1] = np.where(top >= 0, self.origin_mm[2] + (top + 1) * h,
                                np.nan).reshape(r1 - r0, nx)
        return z, xs, ys

    def write_height_png(self, path, pixel_mm: float | None = None, title: str | None = None):
        """Write the top-view height map as a PNG (matplotlib, Agg)."""
        from ._views import write_height_png

        write_height_png(self, path, pixel_mm=pixel_mm, title=title)

    def height_png_bytes(self, pixel_mm: float | None = None, title: str | None = None) -> bytes:
        """The PNG bytes of :meth:`write_height_png`."""
        from ._views import height_png_bytes

        return height_png_bytes(self, pixel_mm=pixel_mm, title=title)

    def surface_stl_bytes(self) -> bytes:
        """The binary STL bytes of :meth:`write_surface_stl`."""
        from ._views import binary_stl_bytes

        return binary_stl_bytes(*self.surface_mesh())

    def surface_mesh(self):
        """Boundary faces of the material (voxel faces, merged to node faces where a tile
        borders air): (vertices (V, 3) mm, triangles (T, 3) int), outward oriented."""
        from ._views import surface_mesh

        return surface_mesh(self)

    def write_surface_stl(self, path) -> int:
        """Write the boundary surface as a binary STL; returns the triangle count."""
        from ._views import write_binary_stl

        v, t = self.surface_mesh()
        write_binary_stl(path, v, t)
        return len(t)


def stl_bounding_box(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners (mm, the mesh's frame) of a closed STL stock, read and checked as
    :meth:`VoxelGrid.from_stl` reads it (InputError naming the file otherwise)."""
    from ._stl import read_closed_mesh

    pts = read_closed_mesh(path).reshape(-1, 3)
    return pts.min(axis=0), pts.max(axis=0)


def _doubled(a: np.ndarray) -> np.ndarray:
    out = np.empty((2 * a.shape[0],) + a.shape[1:], dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


def _regrow_stack(stack: np.ndarray, n: int, used: int) -> np.ndarray:
    out = np.empty(n, dtype=stack.dtype)
    out[:used] = stack[:used]
    return out


def _rows(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return np.ascontiguousarray(a.reshape(-1, 3))


def _unit_rows(a) -> np.ndarray:
    a = _rows(a)
    n = np.linalg.norm(a, axis=1)
    if np.any(~(n > 0)):
        raise ValueError("tool axis of zero length")
    return np.ascontiguousarray(a / n[:, None])
