"""Stocks from STL meshes, the surface mesh, the height map and the volume statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from robomill.errors import InputError
from robomill.toolpath import Stock, StockBox, StockStl
from robomill.cutting.toolshape import ToolShape
from robomill.stock import voxels
from robomill.stock.voxels import VoxelGrid

H = 0.1


def _dense_faces(d: np.ndarray) -> int:
    """Boundary voxel faces of a dense bool grid (outside = air), counted the obvious way."""
    p = np.pad(d, 1)
    return int(sum(np.count_nonzero(np.diff(p.astype(np.int8), axis=a)) for a in range(3)))


def _cut_grid():
    g = VoxelGrid.from_boxes([((0, 0, 0), (14.0, 13.0, 5.0)), ((3, 3, 5), (9.0, 8.0, 6.3))], H)
    g.remove_sweeps(ToolShape(4.0, 1.0, 10.0), [(2.0, -3.0, 4.0), (7.0, 6.0, 9.0)],
                    [(12.0, 15.0, 3.1), (7.0, 6.0, 2.5)], [(0, 0, 1), (0.2, 0.1, 1.0)])
    return g


def test_surface_mesh_is_closed_oriented_and_complete():
    g = _cut_grid()
    v, t = g.surface_mesh()
    tri = v[t]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1).sum()
    # every boundary voxel face exactly once (area), oriented outwards (divergence theorem:
    # the enclosed volume equals the material volume; float error only)
    assert area == pytest.approx(_dense_faces(g.to_dense()) * H * H, rel=1e-9)
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    assert vol == pytest.approx(g.volume_mm3(), rel=1e-9)
    # tiles were written as large squares: far fewer quads than voxel faces
    assert len(t) / 2 < _dense_faces(g.to_dense()) / 3


def test_surface_stl_of_an_uncut_box_is_twelve_triangles(tmp_path):
    g = VoxelGrid.from_boxes([((0, 0, 0), (12.8, 25.6, 12.8))], H)
    n = g.write_surface_stl(tmp_path / "s.stl")
    m = trimesh.load(tmp_path / "s.stl", force="mesh")
    assert n == len(m.faces)
    assert m.volume == pytest.approx(12.8 * 25.6 * 12.8, rel=1e-5)
    assert n <= 4 * 12  # root tile faces split only where the grid boundary cuts them


def test_height_map_and_png(tmp_path):
    g = _cut_grid()
    z, xs, ys = g.height_map(pixel_mm=H)
    d = g.to_dense()
    has = d.any(axis=2)
    top = np.where(has, d.shape[2] - np.argmax(d[:, :, ::-1], axis=2), -1)
    ref = np.where(has, g.origin_mm[2] + top * H, np.nan).T
    np.testing.assert_allclose(z, ref)
    g.write_height_png(tmp_path / "h.png")
    assert (tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_height_map_in_blocks_of_rows_is_the_whole_map(monkeypatch):
    """The map is made a few pixel rows at a time (no full-size temporaries): blocks of 7
    pixels (less than a row) and of 3 rows give the one-block map exactly."""
    g = _cut_grid()
    whole = g.height_map(pixel_mm=H)
    for block in (7, 3 * len(whole[1]) + 1):
        monkeypatch.setattr(voxels, "HEIGHT_BLOCK", block)
        z, xs, ys = g.height_map(pixel_mm=H)
        assert np.array_equal(z, whole[0], equal_nan=True)
    assert len(np.unique(whole[0])) > 1  # the cut shows in the map


def test_volume_statistics():
    g = _cut_grid()
    st = g.stats()
    assert st.initial_mm3 == pytest.approx(14 * 13 * 5 + 6 * 5 * 1.3, abs=1e-6)
    assert st.removed_mm3 == pytest.approx(g.removed_voxels * H ** 3)
    assert st.initial_mm3 - st.removed_mm3 == pytest.approx(st.remaining_mm3)


def test_stl_stock_voxelised_within_the_surface_tolerance(tmp_path):
    # a sphere (icosphere) and a box: the voxel count is within the shell bound
    # A * sqrt(3)/2 * h of the mesh's own volume
    s = trimesh.creation.icosphere(subdivisions=4, radius=4.0)
    s.apply_translation([5.0, 5.0, 5.0])
    b = trimesh.creation.box(extents=(3.0, 2.0, 1.0))
    b.apply_translation([12.0, 2.0, 1.0])
    for mesh, name in ((s, "sphere.stl"), (b, "box.stl")):
        mesh.export(tmp_path / name)
        g = VoxelGrid.from_stock(Stock((StockStl(name, 3),)), base_dir=tmp_path, voxel_mm=H)
        assert abs(g.volume_mm3() - mesh.volume) <= mesh.area * math.sqrt(3) / 2 * H
    # exact checks: the box's faces lie on voxel boundaries (the grid starts at the mesh's
    # bounding box), so every centre is decided exactly; the icosphere lies between its
    # inscribed sphere and its circumscribed one (radius 4)
    gb = VoxelGrid.from_stl(tmp_path / "box.stl", H)
    assert gb.count_voxels() == 30 * 20 * 10 and gb.to_dense().all()
    g = VoxelGrid.from_stl(tmp_path / "sphere.stl", H)
    X, Y, Z = np.meshgrid(*(g.voxel_centres(q) for q in range(3)), indexing="ij")
    r = np.sqrt((X - 5) ** 2 + (Y - 5) ** 2 + (Z - 5) ** 2)
    tri = s.triangles
    nrm = s.face_normals
    r_in = float(np.min(np.einsum("ij,ij->i", tri[:, 0] - 5.0, nrm)))
    d = g.to_dense()
    assert d[r < r_in - 1e-9].all()
    assert not d[r > 4.0 + 1e-9].any()


def test_open_or_missing_stl_is_refused_with_the_file_name(tmp_path):
    b = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    open_mesh = trimesh.Trimesh(b.vertices, b.faces[:-1], process=False)
    open_mesh.export(tmp_path / "open.stl")
    with pytest.raises(InputError, match=r"open\.stl.*not closed"):
        VoxelGrid.from_stl(tmp_path / "open.stl")
    with pytest.raises(InputError, match=r"missing\.stl.*not found"):
        VoxelGrid.from_stl(tmp_path / "missing.stl")
    (tmp_path / "junk.stl").write_text("not a mesh")
    with pytest.raises(InputError, match=r"junk\.stl"):
        VoxelGrid.from_stl(tmp_path / "junk.stl")


def test_stock_of_boxes_from_annotations():
    st = Stock((StockBox((0, 0, 0), (10, 5, 2), 4), StockBox((0, 2, 0), (10, 5, 3), 5)))
    g = VoxelGrid.from_stock(st)
    assert g.volume_mm3() == pytest.approx(10 * 5 * 2 + 10 * 3 * 1)
    with pytest.raises(InputError):
        VoxelGrid.from_stock(Stock(()))


def _reference_stl_grid(tris, h):
    """The slow, obvious voxelisation: every column's runs of the whole grid at once
    (``voxelise_columns``), set voxel by voxel (``set_columns``), then pruned."""
    from robomill.stock import _voxel_kernels as K
    from robomill.stock._stl import voxelise_columns

    lo = tris.reshape(-1, 3).min(axis=0)
    hi = tris.reshape(-1, 3).max(axis=0)
    dims = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(np.int64), 1)
    g = VoxelGrid(lo, dims, h)
    cols = voxelise_columns(tris, lo, h, dims)
    start = 0
    while True:
        st, start = K.set_columns(*g.arrays, cols, start)
        if st == K.ST_OK:
            break
        g._grow(st)
    K.prune(*g.arrays, g.dims)
    return g


def _meshes():
    import trimesh.creation as tc

    big = tc.box(extents=(300.0, 270.0, 2.0))             # one tile-uniform slab, 3 x 3 tiles
    big.apply_translation([150.0, 135.0, 1.0])
    tor = tc.torus(major_radius=14.0, minor_radius=5.0)    # holes: two runs per column
    tor.apply_transform(trimesh.transformations.rotation_matrix(0.3, [1, 0.2, 0]))
    cap = tc.capsule(height=30.0, radius=6.0)              # tilted: columns all differ
    cap.apply_transform(trimesh.transformations.rotation_matrix(0.7, [0, 1, 0]))
    two = trimesh.util.concatenate([tc.box(extents=(5, 5, 5)),
                                    tc.icosphere(subdivisions=2, radius=3.0)
                                    .apply_translation([20.0, 0.0, 40.0])])
    return {"slab": (big, 0.5), "torus": (tor, 0.13), "capsule": (cap, 0.11),
            "two solids": (two, 0.1)}


@pytest.mark.parametrize("name", list(_meshes()))
def test_tiled_stl_voxelisation_equals_the_column_by_column_reference(tmp_path, name):
    """VoxelGrid.from_stl (tile by tile, wholly material level-1 children written as tiles)
    gives exactly the voxels of the reference that sets every voxel of every column's runs:
    the same centres decide (the same crossings), so the grids agree voxel for voxel, and the
    pruned trees hold the same material count. Exact: no tolerance."""
    mesh, h = _meshes()[name]
    mesh.export(tmp_path / "m.stl")
    g = VoxelGrid.from_stl(tmp_path / "m.stl", h)
    from robomill.stock._stl import read_closed_mesh

    ref = _reference_stl_grid(read_closed_mesh(tmp_path / "m.stl"), h)
    assert np.array_equal(g.dims, ref.dims) and np.array_equal(g.origin_mm, ref.origin_mm)
    assert g.count_voxels() == ref.count_voxels() > 0
    if int(np.prod(g.dims)) <= 40_000_000:
        assert np.array_equal(g.to_dense(), ref.to_dense())
    else:  # the slab: every voxel centre inside the box is material
        assert g.count_voxels() == int(np.prod(g.dims))


def test_a_wide_stl_stock_is_voxelised_without_a_voxel_per_column_in_memory(tmp_path):
    """A 1 000 x 900 x 20 mm slab at 0.1 mm (1.8e10 voxels, 9e7 columns) is one tile per
    level-1 child: material count exact, a tree of a few MB (the whole-grid column runs
    would need ~3 GB and the voxel-by-voxel fill minutes)."""
    import trimesh.creation as tc

    b = tc.box(extents=(1000.0, 900.0, 20.0))
    b.apply_translation([500.0, 450.0, 10.0])
    b.export(tmp_path / "wide.stl")
    g = VoxelGrid.from_stl(tmp_path / "wide.stl", 0.1)
    assert g.count_voxels() == 10_000 * 9_000 * 200
    assert g.nbytes() < 200e6
