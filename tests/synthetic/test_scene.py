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


def test_heading_spread_draws_road_aligned_traffic():
    """``heading_spread=s``: yaws within ``s`` of 0 or pi, both ways, filling [-s, s]; the
    objects themselves are mostly the default scene's (only the yaw draw is remapped)."""
    spread, turns, ways, kept, total = 0.3, [], set(), 0, 0
    for frame in range(20):
        default = sample_scene(2, frame).objects
        road = sample_scene(2, frame, heading_spread=spread).objects
        for obj in road:
            assert -math.pi <= obj.yaw <= math.pi
            turn = math.remainder(obj.yaw, math.pi)   # offset from the nearer of 0 / pi
            assert abs(turn) <= spread + 1e-12
            turns.append(turn)
            ways.add(abs(obj.yaw) > math.pi / 2)
        same = {(o.x, o.y, o.l, o.color) for o in default}
        kept += sum((o.x, o.y, o.l, o.color) in same for o in road)
        total += len(road)
    assert ways == {True, False}
    assert min(turns) < -0.8 * spread and max(turns) > 0.8 * spread
    assert kept / total > 0.7
    assert {o.yaw for o in sample_scene(2, 0, heading_spread=0.0).objects} <= {0.0, math.pi}


@pytest.mark.parametrize('spread', [-0.1, 2.0, float('nan')])
def test_heading_spread_outside_a_quarter_turn_is_refused(spread):
    with pytest.raises(ValueError, match='heading_spread'):
        sample_scene(0, 0, heading_spread=spread)


def test_azimuth_keeps_the_objects_in_the_sector_and_defaults_to_all_around():
    sector = (-0.7, 0.7)
    azimuths = [math.atan2(o.y, o.x) for f in range(10)
                for o in sample_scene(5, f, azimuth=sector).objects]
    assert len(azimuths) >= 100
    assert sector[0] <= min(azimuths) < -0.6 and 0.6 < max(azimuths) <= sector[1]
    assert sample_scene(5, 1, azimuth=(-math.pi, math.pi)) == sample_scene(5, 1)


@pytest.mark.parametrize('azimuth', [(0.5, 0.5), (1.0, -1.0), (-4.0, 0.0), (0.0, float('nan'))])
def test_an_empty_or_out_of_circle_azimuth_range_is_refused(azimuth):
    with pytest.raises(ValueError, match='azimuth'):
        sample_scene(0, 0, azimuth=azimuth)
