"""Mesh rasteriser: hand-computed pixel sets, polygon-fill agreement, z-buffer, near plane."""
import numpy as np
import pytest
import shapely
import torch
import trimesh
from shapely.geometry import Polygon

from mono3d_plugins.geometry.mesh_raster import (
    clip_project_faces,
    mesh_silhouette,
    rasterize_mesh,
    rasterize_meshes,
)
from mono3d_plugins.geometry.rotations import euler_to_matrix

K = np.array([[10.0, 0.0, 50.0], [0.0, 10.0, 50.0], [0.0, 0.0, 1.0]])
#: a car of ~1.8 x 4.4 m at 12 m covers ~20 x 40 px
K_CAR = np.array([[150.0, 0.0, 50.0], [0.0, 150.0, 50.0], [0.0, 0.0, 1.0]])


def pixels(mask):
    """The set of (column, row) of the True pixels."""
    rows, cols = np.nonzero(mask)
    return set(zip(cols.tolist(), rows.tolist()))


def square(x0, y0, x1, y1, z):
    verts = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
    return verts, np.array([[0, 1, 2], [0, 2, 3]])


def test_square_hand_computed():
    """Image-plane square [1, 4] x [1, 3]: centres i + 0.5 in it are i in 1..3, j in 1..2."""
    cam = np.array([[2.0, 0, 0], [0, 2.0, 0], [0, 0, 1]])
    verts, faces = square(1.0, 1.0, 4.0, 3.0, 2.0)   # z = 2, f = 2: projects to itself
    mask = mesh_silhouette(verts, faces, cam, (5, 6))
    assert pixels(mask) == {(i, j) for i in (1, 2, 3) for j in (1, 2)}


def test_triangle_closed_edges_hand_computed():
    """Triangle (0,0), (4,0), (0,4): centres with (i + .5) + (j + .5) <= 4, edge included."""
    cam = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]])
    verts = np.array([[0.0, 0, 1], [4, 0, 1], [0, 4, 1]])
    for faces in (np.array([[0, 1, 2]]), np.array([[0, 2, 1]])):   # both windings
        mask = mesh_silhouette(verts, faces, cam, (5, 5))
        assert pixels(mask) == {(i, j) for i in range(5) for j in range(5) if i + j <= 3}


def test_off_image_parts_are_cut():
    cam = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]])
    verts, faces = square(-3.0, -2.0, 2.0, 10.0, 1.0)
    mask = mesh_silhouette(verts, faces, cam, (4, 4))
    assert pixels(mask) == {(i, j) for i in (0, 1) for j in range(4)}


def posed_car_box(seed=0):
    """A subdivided, rotated, translated box (~1.2k faces) in front of K."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.box(extents=(1.8, 1.5, 4.4))
    mesh = mesh.subdivide().subdivide().subdivide()
    mesh.vertices += rng.normal(scale=0.05, size=mesh.vertices.shape)
    rot = euler_to_matrix(torch.tensor(rng.uniform(-0.6, 0.6, 3))).numpy()
    return mesh.vertices @ rot.T + np.array([0.5, 0.3, 12.0]), np.asarray(mesh.faces)


def test_silhouette_equals_polygon_union_away_from_boundary():
    """Against shapely's union of the projected triangles: every pixel centre farther
    than 1e-9 from the polygon boundary is classified exactly as the polygon says."""
    verts, faces = posed_car_box()
    size = (100, 100)
    mask = mesh_silhouette(verts, faces, K_CAR, size)
    uv, _, _ = clip_project_faces(verts, faces, K_CAR)
    poly = shapely.union_all([Polygon(t) for t in uv])
    jj, ii = np.mgrid[0:size[0], 0:size[1]]
    cu, cv = ii.ravel() + 0.5, jj.ravel() + 0.5
    inside = shapely.contains_xy(poly, cu, cv)
    far = shapely.distance(poly.boundary, shapely.points(cu, cv)) > 1e-9
    assert far.sum() > 0.99 * far.size
    np.testing.assert_array_equal(mask.ravel()[far], inside[far])
    # the pixel count is the polygon area up to the band of pixels the boundary crosses
    assert abs(mask.sum() - poly.area) < poly.length
    assert mask.sum() > 500


def test_zbuffer_picks_nearer_face_whatever_the_order():
    near = square(-1.0, -1.0, 1.0, 1.0, 2.0)
    far = square(0.0, 0.0, 3.0, 3.0, 4.0)
    for first, second, near_k in ((near, far, 0), (far, near, 1)):
        out = rasterize_meshes([first, second], K, (100, 100))
        both = mesh_silhouette(*near, K, (100, 100)) & mesh_silhouette(*far, K, (100, 100))
        assert both.sum() > 10
        assert np.all(out.mesh_index[both] == near_k)
        np.testing.assert_allclose(out.depth[both], 2.0)
        only_far = mesh_silhouette(*far, K, (100, 100)) & ~both
        assert np.all(out.mesh_index[only_far] == 1 - near_k)
        np.testing.assert_allclose(out.depth[only_far], 4.0)
        assert out.coverage.tolist() == [mesh_silhouette(*m, K, (100, 100)).sum()
                                         for m in (first, second)]
        empty = out.mesh_index < 0
        assert np.all(np.isinf(out.depth[empty])) and np.all(out.face_index[empty] == -1)
    # faces of one mesh: the face index is the nearer face's
    verts = np.concatenate([far[0], near[0]])
    faces = np.concatenate([far[1], near[1] + 4])
    out = rasterize_mesh(verts, faces, K, (100, 100))
    assert set(np.unique(out.face_index[both]).tolist()) <= {2, 3}


def test_depth_is_perspective_correct():
    """A tilted plane z = 4 + 0.5 x: the depth at each centre is the ray-plane hit."""
    verts = np.array([[-2.0, -2, 3], [2, -2, 5], [2, 2, 5], [-2, 2, 3]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    out = rasterize_mesh(verts, faces, K, (100, 100))
    rows, cols = np.nonzero(np.isfinite(out.depth))
    x_over_z = (cols + 0.5 - 50) / 10
    want = 4 / (1 - 0.5 * x_over_z)
    np.testing.assert_allclose(out.depth[rows, cols], want, rtol=1e-12)


def test_near_plane_clips_faces_behind_the_camera():
    """A = (0, 0, 2) in front, B, C behind: only the part with z >= near is drawn."""
    verts = np.array([[0.0, 0, 2], [1, 0, -1], [0, 1, -1]])
    faces = np.array([[0, 1, 2]])
    mask = mesh_silhouette(verts, faces, K, (100, 100), near=1.0)
    # clipped at z = 1: (0, 0, 2), (1/3, 0, 1), (0, 1/3, 1) -> pixels u, v >= 50,
    # (u - 50) + (v - 50) <= 10 / 3
    want = {(i, j) for i in range(100) for j in range(100)
            if i >= 50 and j >= 50 and (i - 49.5) + (j - 49.5) <= 10 / 3}
    assert len(want) == 6
    assert pixels(mask) == want
    # one vertex behind, two in front: the quadrilateral part
    verts2 = np.array([[0.0, 0, -1], [1, 0, 2], [0, 1, 2]])
    uv, w, face = clip_project_faces(verts2, faces, K, near=1.0)
    assert len(uv) == 2 and np.all(face == 0) and np.all(w >= 1.0 - 1e-12)
    quad = shapely.union_all([Polygon(t) for t in uv])
    # cuts at z = 1: (2/3, 0, 1), (0, 2/3, 1) -> (50 + 20/3, 50), (50, 50 + 20/3); B, C at z = 2
    want_poly = Polygon([(50 + 20 / 3, 50), (55, 50), (50, 55), (50, 50 + 20 / 3)])
    assert quad.symmetric_difference(want_poly).area < 1e-9
    # all behind: nothing
    assert not mesh_silhouette(verts - [0, 0, 3], faces, K, (100, 100)).any()


def test_large_mesh_is_chunked_identically(monkeypatch):
    import mono3d_plugins.geometry.mesh_raster as mr
    verts, faces = posed_car_box(seed=1)
    full = rasterize_mesh(verts, faces, K_CAR, (100, 100))
    assert (full.face_index >= 0).sum() > 500
    monkeypatch.setattr(mr, '_CHUNK', 997)
    chunked = rasterize_mesh(verts, faces, K_CAR, (100, 100))
    np.testing.assert_array_equal(full.depth, chunked.depth)
    np.testing.assert_array_equal(full.face_index, chunked.face_index)


def test_bad_meshes_raise_named_errors():
    verts, faces = square(0.0, 0.0, 1.0, 1.0, 2.0)
    with pytest.raises(ValueError, match=r'car_a: face indices must be in \[0, 3\]'):
        rasterize_meshes([(verts, faces + 1)], K, (10, 10), names=['car_a'])
    with pytest.raises(ValueError, match='vertices must have shape'):
        mesh_silhouette(verts[:, :2], faces, K, (10, 10))
    with pytest.raises(ValueError, match='near must be > 0'):
        mesh_silhouette(verts, faces, K, (10, 10), near=0.0)
