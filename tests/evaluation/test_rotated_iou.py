"""rotate_iou_cpu_eval against shapely, exact cases and the upstream CUDA kernel (simulated)."""
import importlib.util
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import shapely

from mono3d_plugins.evaluation import rotate_iou_cpu_eval


def _random_boxes(rng, num, spread=2.0):
    """``(num, 5)`` boxes (x, y, w, h, angle), many overlapping, a few very thin."""
    sizes = rng.uniform(0.2, 4.0, (num, 2))
    sizes[::17, 0] = 0.01
    return np.concatenate([rng.uniform(-spread, spread, (num, 2)), sizes,
                           rng.uniform(-2 * np.pi, 2 * np.pi, (num, 1))], axis=1)


def _polygons(boxes):
    """Shapely polygons of boxes whose local (u, v) sits at (c u + s v, -s u + c v) + centre.

    That is upstream's clockwise convention (``rbbox_to_corners``), written independently.
    """
    half = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]]) * 0.5
    polys = []
    for x, y, w, h, angle in boxes:
        c, s = math.cos(angle), math.sin(angle)
        local = half * [w, h]
        world = np.stack([c * local[:, 0] + s * local[:, 1] + x,
                          -s * local[:, 0] + c * local[:, 1] + y], axis=1)
        polys.append(shapely.Polygon(world))
    return np.array(polys, dtype=object)


def _shapely_overlaps(boxes, query_boxes, criterion):
    """Reference ``(N, K)`` overlaps with upstream's criterion semantics."""
    inter = shapely.area(shapely.intersection(_polygons(boxes)[:, None],
                                              _polygons(query_boxes)[None, :]))
    area_box = (boxes[:, 2] * boxes[:, 3])[:, None]
    area_query = (query_boxes[:, 2] * query_boxes[:, 3])[None, :]
    if criterion == -1:
        return inter / (area_box + area_query - inter)
    if criterion == 0:
        return inter / area_query
    if criterion == 1:
        return inter / area_box
    return inter


@pytest.mark.parametrize('criterion', [-1, 0, 1, 2])
def test_matches_shapely_on_random_boxes(criterion):
    rng = np.random.default_rng(20261211)
    boxes, query_boxes = _random_boxes(rng, 400), _random_boxes(rng, 40)
    ours = rotate_iou_cpu_eval(boxes, query_boxes, criterion)
    ref = _shapely_overlaps(boxes, query_boxes, criterion)
    assert ours.shape == (400, 40) and ours.dtype == np.float32
    assert (ref > 0).mean() > 0.3  # the test exercises real intersections
    # float32 output of float64 arithmetic: measured max errors 3.0e-8 on the ratios
    # (criteria -1, 0, 1; values <= 1) and 4.6e-7 on the raw areas (criterion 2, up to 11)
    assert np.abs(ours - ref).max() < (1e-7 if criterion != 2 else 1e-6)


def test_threaded_and_single_threaded_paths_agree():
    # 400 x 200 pairs take the prange path; blocks of 100 rows the single-threaded one.
    rng = np.random.default_rng(3)
    boxes, query_boxes = _random_boxes(rng, 400), _random_boxes(rng, 200)
    blocks = [rotate_iou_cpu_eval(boxes[i:i + 100], query_boxes) for i in range(0, 400, 100)]
    np.testing.assert_array_equal(rotate_iou_cpu_eval(boxes, query_boxes), np.concatenate(blocks))


def test_identical_boxes_have_iou_one():
    boxes = _random_boxes(np.random.default_rng(1), 300)
    boxes[:, 2:4] = np.maximum(boxes[:, 2:4], 0.1)
    iou = rotate_iou_cpu_eval(boxes, boxes)
    np.testing.assert_allclose(np.diag(iou), 1.0, atol=1e-6)


def test_disjoint_and_touching_boxes_have_zero_overlap():
    boxes = np.array([[0.0, 0.0, 2.0, 1.0, 0.3]])
    far = np.array([[10.0, -7.0, 2.0, 1.0, 1.1]])
    # Same orientation, shifted by exactly its length along its own axis: edges touch.
    c, s = math.cos(0.3), math.sin(0.3)
    touching = np.array([[2.0 * c, -2.0 * s, 2.0, 1.0, 0.3]])
    for other in (far, touching):
        for criterion in (-1, 0, 1, 2):
            assert rotate_iou_cpu_eval(boxes, other, criterion)[0, 0] == pytest.approx(0.0,
                                                                                      abs=1e-6)


def test_unit_squares_rotated_45_degrees_about_shared_centre():
    # The intersection is a regular octagon: the unit square minus four right isosceles
    # corner triangles of height (sqrt2 - 1) / 2, i.e. 1 - 4 ((sqrt2 - 1) / 2)^2 = 2 (sqrt2 - 1),
    # so IoU = 2 (sqrt2 - 1) / (2 - 2 (sqrt2 - 1)) = 1 / sqrt2.
    square = np.array([[0.4, -1.3, 1.0, 1.0, 0.0]])
    rotated = np.array([[0.4, -1.3, 1.0, 1.0, np.pi / 4]])
    assert rotate_iou_cpu_eval(square, rotated, 2)[0, 0] == pytest.approx(2 * (math.sqrt(2) - 1),
                                                                          abs=1e-6)
    assert rotate_iou_cpu_eval(square, rotated)[0, 0] == pytest.approx(1 / math.sqrt(2), abs=1e-6)


def test_rotation_is_clockwise_like_upstream():
    # A 4 x 0.4 bar at +45 deg: clockwise rotation lays its long axis along (1, -1), so a
    # 0.2 x 0.2 square centred at (1, -1) lies inside it and one at (1, 1) misses it.
    bar = np.array([[0.0, 0.0, 4.0, 0.4, np.pi / 4]])
    squares = np.array([[1.0, -1.0, 0.2, 0.2, 0.0], [1.0, 1.0, 0.2, 0.2, 0.0]])
    np.testing.assert_allclose(rotate_iou_cpu_eval(squares, bar, 2), [[0.04], [0.0]], atol=1e-7)


def test_criterion_normalisation_follows_the_cuda_kernel():
    # A unit box inside a 4 x 2 box (same angle): intersection 1. Upstream's kernel divides by
    # the *query* box's area for criterion 0 and by the box's area for criterion 1.
    small = np.array([[0.1, 0.2, 1.0, 1.0, 0.3]])
    big = np.array([[0.0, 0.0, 4.0, 2.0, 0.3]])
    expected = {-1: 1 / 8, 0: 1 / 8, 1: 1.0, 2: 1.0}
    for criterion, value in expected.items():
        assert rotate_iou_cpu_eval(small, big, criterion)[0, 0] == pytest.approx(value, abs=1e-6)
    assert rotate_iou_cpu_eval(big, small, 0)[0, 0] == pytest.approx(1.0, abs=1e-6)


def test_collinear_edges_and_rigid_motion_invariance():
    # Boxes sharing three edges (partly): intersection 1, IoU 1/2; rotating the whole scene
    # clockwise by phi about the origin (centres rotated, angles + phi) changes nothing.
    boxes = np.array([[0.0, 0.0, 2.0, 1.0, 0.0]])
    query = np.array([[0.5, 0.0, 1.0, 1.0, 0.0]])
    for phi in (0.0, 0.7, np.pi / 2, -2.5):
        c, s = math.cos(phi), math.sin(phi)
        moved = [np.array([[c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2], b[3], b[4] + phi]])
                 for b in (boxes[0], query[0])]
        assert rotate_iou_cpu_eval(*moved)[0, 0] == pytest.approx(0.5, abs=1e-6)


def test_empty_inputs_and_bad_shapes():
    assert rotate_iou_cpu_eval(np.zeros((0, 5)), np.ones((3, 5))).shape == (0, 3)
    assert rotate_iou_cpu_eval(np.ones((2, 5)), np.zeros((0, 5))).shape == (2, 0)
    with pytest.raises(ValueError, match=r'query_boxes must have shape \(M, 5\)'):
        rotate_iou_cpu_eval(np.ones((2, 5)), np.ones((2, 7)))


_RUN_UPSTREAM_KERNEL = textwrap.dedent("""
    import importlib.util, sys
    import numpy as np
    spec = importlib.util.spec_from_file_location('upstream_rotate_iou', sys.argv[1])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    boxes, query_boxes = np.load(sys.argv[2]), np.load(sys.argv[3])
    np.save(sys.argv[4], np.stack([module.rotate_iou_gpu_eval(boxes, query_boxes, c)
                                   for c in (-1, 0, 1, 2)]))
""")


def test_matches_upstream_cuda_kernel_in_the_numba_simulator(tmp_path):
    """Same numbers as upstream's kernel (run by numba's CUDA simulator) in general position.

    Boxes are random, so no edges coincide: there the float32 kernel is known to drop
    vertices (see :mod:`mono3d_plugins.compat.kitti_rotated_iou`).
    """
    package = Path(importlib.util.find_spec('mmdet3d').submodule_search_locations[0])
    kernel_file = package / 'evaluation' / 'functional' / 'kitti_utils' / 'rotate_iou.py'
    rng = np.random.default_rng(7)
    boxes, query_boxes = _random_boxes(rng, 16), _random_boxes(rng, 12)
    np.save(tmp_path / 'boxes.npy', boxes)
    np.save(tmp_path / 'query_boxes.npy', query_boxes)
    out = tmp_path / 'upstream.npy'
    subprocess.run([sys.executable, '-c', _RUN_UPSTREAM_KERNEL, str(kernel_file),
                    str(tmp_path / 'boxes.npy'), str(tmp_path / 'query_boxes.npy'), str(out)],
                   env=dict(os.environ, NUMBA_ENABLE_CUDASIM='1'), check=True, timeout=300)
    upstream = np.load(out)
    ours = np.stack([rotate_iou_cpu_eval(boxes, query_boxes, c) for c in (-1, 0, 1, 2)])
    assert (upstream[0] > 0).mean() > 0.3
    # the upstream kernel computes in float32: measured max differences 1.2e-7 (IoU),
    # 2.0e-6 / 6.5e-6 (criteria 0 / 1), 9.5e-7 (area)
    assert np.abs(ours - upstream).max() < 1e-5
