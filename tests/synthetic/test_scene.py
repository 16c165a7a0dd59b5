"""Scene sampling: determinism, placement, sizes."""
import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from mono3d_plugins.synthetic import TAXONOMIES, get_taxonomy, sample_scene
from mono3d_plugins.synthetic.scene import EGO_FOOTPRINT


def test_same_seed_same_scene_other_seed_other_scene():
    assert sample_scene(3, 5) == sample_scene(3, 5)
    assert sample_scene(3, 5) != sample_scene(4, 5)
    assert sample_scene(3, 5) != sample_scene(3, 6)


@pytest.mark.parametrize('taxonomy', sorted(TAXONOMIES))
def test_objects_are_placed_sized_and_labelled_as_documented(taxonomy):
    tax = get_taxonomy(taxonomy)
    by_name = {c.name: c for c in tax.classes}
    ego = Polygon([(x * EGO_FOOTPRINT[0] / 2, y * EGO_FOOTPRINT[1] / 2)
                   for x, y in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    seen = set()
    for frame in range(6):
        objects = sample_scene(11, frame, taxonomy).objects
        assert len(objects) >= 10
        polys = [Polygon(o.footprint()) for o in objects]
        for i, (obj, poly) in enumerate(zip(objects, polys)):
            cls = by_name[obj.name]
            seen.add(obj.name)
            assert obj.label == cls.label
            assert 5.0 <= math.hypot(obj.x, obj.y) <= 60.0
            assert -math.pi <= obj.yaw < math.pi
            size = np.array([obj.l, obj.h, obj.w])
            assert np.all(np.abs(size - cls.size_mean) <= 2 * np.array(cls.size_std) + 1e-9)
            assert poly.area == pytest.approx(obj.l * obj.w)
            assert not poly.intersects(ego)
            for other in polys[i + 1:]:
                assert poly.distance(other) >= 0.3 - 1e-9
    assert {'Car', 'Pedestrian', 'Cyclist'} <= seen or taxonomy != 'kitti'
    assert len(seen) >= 6 or taxonomy != 'nuscenes'


def test_unknown_taxonomy_and_bad_seed():
    with pytest.raises(ValueError, match="'waymo'.*kitti, nuscenes"):
        sample_scene(0, 0, 'waymo')
    with pytest.raises(ValueError, match='seed'):
        sample_scene(-1, 0)
