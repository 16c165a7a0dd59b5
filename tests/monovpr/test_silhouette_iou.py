"""Mean silhouette IoU over rendered views: exact box silhouettes, the view set, symmetry."""
import numpy as np
import pytest

from mono3d_plugins.monovpr.silhouette_iou import SilhouetteViews, packed_iou, view_rotations
from tests.support.meshes import BOX_FACES, box_vertices


def centres_within(half_width: float, size: int) -> int:
    """Pixels ``i`` of ``0 .. size-1`` whose centre ``i + 0.5`` is within ``half_width`` of the
    image centre (the package's pixel rule, written independently)."""
    centres = np.arange(size) + 0.5
    return int((np.abs(centres - size / 2) <= half_width).sum())


def test_face_on_box_silhouettes_are_the_near_face_rectangles():
    """Viewed along z, an axis-aligned box's silhouette is its near face projected: a
    rectangle of half-widths ``f h / (d - h_z)``; the IoU of two nested boxes is the ratio
    of the rectangles' pixel counts."""
    size, distance, radius = 64, 10.0, 3.0
    views = SilhouetteViews(BOX_FACES, image_size=size, distance=distance, radius=radius,
                            rotations=np.eye(3)[None])
    focal = size / 2 * distance / radius
    big, small = (2.2, 0.8, 1.0), (1.3, 0.5, 0.6)

    def pixels(h):
        near = distance - h[2]
        return centres_within(focal * h[0] / near, size) * centres_within(focal * h[1] / near,
                                                                         size)

    render = views.render(box_vertices(big))
    assert np.unpackbits(render).sum() == pixels(big)
    assert views.iou(box_vertices(big), box_vertices(small)) == pytest.approx(
        pixels(small) / pixels(big), abs=1e-12)


def test_iou_is_one_for_the_same_mesh_symmetric_and_below_one_otherwise():
    views = SilhouetteViews(BOX_FACES, num_views=12, image_size=48)
    a, b = box_vertices((2.2, 0.8, 0.9)), box_vertices((2.0, 0.9, 0.7), centre=(0.1, 0, 0))
    assert views.iou(a, a) == 1.0
    assert views.iou(a, b) == views.iou(b, a)
    assert 0.5 < views.iou(a, b) < 1.0
    assert views.iou(a, box_vertices((1.1, 0.4, 0.45))) < views.iou(a, b)


def test_views_are_seeded_rotations_uniform_on_so3():
    rot = view_rotations(2000, seed=0)
    assert np.allclose(rot @ rot.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    assert np.array_equal(rot[:100], view_rotations(100, seed=0))
    assert not np.allclose(view_rotations(100, seed=1), rot[:100])
    # uniform: each rotated axis averages to 0, its squared components to 1/3
    axes = rot[:, :, 2]
    assert np.abs(axes.mean(0)).max() < 0.05
    assert np.abs((axes ** 2).mean(0) - 1 / 3).max() < 0.03


def test_packed_iou_counts_bits_and_empty_views():
    a = np.packbits(np.array([[1, 1, 0, 0, 0, 0, 0, 0], [0] * 8], dtype=bool), axis=1)
    b = np.packbits(np.array([[0, 1, 1, 0, 0, 0, 0, 0], [0] * 8], dtype=bool), axis=1)
    assert packed_iou(a, b) == pytest.approx((1 / 3 + 1.0) / 2)


def test_bad_meshes_are_named():
    with pytest.raises(ValueError, match='faces must have shape'):
        SilhouetteViews(np.zeros((0, 3)))
    views = SilhouetteViews(BOX_FACES, num_views=2, image_size=16)
    with pytest.raises(ValueError, match='vertices must have shape'):
        views.render(np.zeros((8, 2)))
    with pytest.raises(ValueError, match='face indices'):
        views.render(np.zeros((4, 3)))
