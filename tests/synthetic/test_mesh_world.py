"""Synthetic mesh world: template, deformations, raw ApolloCar3D files, seeding, placement."""
import filecmp
import json
import os.path as osp

import numpy as np
import pytest
import torch
import trimesh

from mono3d_plugins.datasets.apollocar3d_raw import (
    car_model_path,
    read_camera,
    read_car_model,
    read_car_poses,
    read_split,
)
from mono3d_plugins.geometry.rotations import euler_to_matrix
from mono3d_plugins.synthetic.mesh_world import (
    HALF_EXTENTS,
    car_template,
    deformation_basis,
    generate_mesh_world,
    load_world_shapes,
    scaled_camera,
)


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    return generate_mesh_world(str(tmp_path_factory.mktemp('mesh_world')), train=3, val=2,
                               seed=3, progress=False)


def test_template_is_a_closed_outward_car_box():
    verts, faces = car_template()
    assert verts.shape == (642, 3) and faces.shape == (1280, 3)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    assert mesh.is_watertight and mesh.volume > 0   # outward winding
    np.testing.assert_allclose(verts.max(0), HALF_EXTENTS, atol=1e-3)
    np.testing.assert_allclose(verts.min(0), -np.asarray(HALF_EXTENTS), atol=1e-3)
    # the roof is lower at the bumpers than over the cabin
    assert verts[np.abs(verts[:, 2]) > 1.9, 1].max() < 0.55
    assert verts[np.abs(verts[:, 2]) < 0.5, 1].max() > 0.7


def test_deformations_scale_axes():
    verts, faces = car_template(subdivisions=2)
    basis = deformation_basis(verts, faces)
    assert basis.shape == (5, len(verts), 3)
    np.testing.assert_allclose(basis[0], verts * [0.08, 0, 0])
    np.testing.assert_allclose(basis[2], verts * [0, 0, 0.10])
    # hood (front) and trunk (rear) offsets: up to 8 cm, upper half only, box kept
    hood, trunk = np.linalg.norm(basis[3], axis=1), np.linalg.norm(basis[4], axis=1)
    assert 0.05 < hood.max() <= 0.08 and 0.05 < trunk.max() <= 0.08
    assert np.all(hood[verts[:, 2] < 0.5] < 1e-4) and np.all(trunk[verts[:, 2] > -0.5] < 1e-4)
    assert np.all(hood[verts[:, 1] < 0] < 1e-4)
    deformed = verts + basis[3] + basis[4]
    np.testing.assert_allclose(deformed.max(0), verts.max(0), atol=2e-3)


def test_scaled_camera_keeps_the_field_of_view():
    cam = scaled_camera(256)
    assert (cam['width'], cam['height']) == (256, 205)
    assert cam['fx'] / 256 == pytest.approx(2304.54786556982 / 3384)
    assert cam['cy'] / 205 == pytest.approx(1354.98486439791 / 2710)


def test_raw_files_read_back(world):
    root = world['root']
    shapes = load_world_shapes(root)
    assert read_camera(root) == pytest.approx(world['camera'])
    for k, car_id in enumerate(shapes['car_ids']):
        verts, faces = read_car_model(car_model_path(root, int(car_id)))
        np.testing.assert_allclose(verts, shapes['model_vertices'][k], atol=1e-12)
        np.testing.assert_array_equal(faces, shapes['faces'])
    np.testing.assert_allclose(
        shapes['model_vertices'],
        shapes['template'] + np.einsum('mk,kvc->mvc', shapes['coefficients'], shapes['basis']))
    assert read_split(osp.join(root, 'split', 'train.txt')) == sorted(
        n for n, s in world['images'].items() if s == 'train')
    assert len(read_split(osp.join(root, 'split', 'val.txt'))) == 2
    for name, cars in world['cars'].items():
        poses = read_car_poses(osp.join(root, 'car_poses', name + '.json'),
                               known_ids=shapes['car_ids'])
        assert [p['car_id'] for p in poses] == [c['car_id'] for c in cars]
        for p, c in zip(poses, cars):
            np.testing.assert_allclose(p['pose'], np.concatenate([c['euler'],
                                                                  c['translation']]))


def test_cars_stand_upright_on_the_road(world):
    """Road frame = R_x(tilt) camera frame; wheels on y_road = camera height, roof up."""
    road_from_cam = euler_to_matrix(torch.tensor([0.16, 0.0, 0.0], dtype=torch.float64)).numpy()
    n = 0
    for cars in world['cars'].values():
        for car in cars:
            lowest = (car['vertices'] @ road_from_cam.T)[:, 1].max()
            # road slope jitter +-0.02 rad over a <= 2.5 m half length
            assert abs(lowest - 2.1) < 0.06
            up = road_from_cam @ euler_to_matrix(torch.from_numpy(car['euler'])).numpy() @ [0, 1, 0]
            assert up[1] < -0.999          # object +y is road up (-y)
            assert car['euler'][1] >= -np.pi / 2 and car['euler'][1] <= np.pi / 2
            n += 1
    assert n >= 5


def test_seeded_and_deterministic(world, tmp_path):
    again = generate_mesh_world(str(tmp_path), train=3, val=2, seed=3, progress=False)
    names = sorted(world['images'])
    assert names == sorted(again['images'])
    for name in names:
        for sub, ext in (('images', '.jpg'), ('car_poses', '.json')):
            assert filecmp.cmp(osp.join(world['root'], sub, name + ext),
                               osp.join(again['root'], sub, name + ext), shallow=False)
    other = generate_mesh_world(str(tmp_path / 'other'), train=1, val=0, seed=4, progress=False)
    with open(osp.join(other['root'], 'synthetic_world.json')) as f:
        assert json.load(f)['seed'] == 4
    assert not np.array_equal(load_world_shapes(other['root'])['coefficients'],
                              load_world_shapes(world['root'])['coefficients'])


def test_bad_arguments():
    with pytest.raises(ValueError, match='min_cars 3 > max_cars 2'):
        generate_mesh_world('/nonexistent', min_cars=3, max_cars=2)
    with pytest.raises(ValueError, match='train must be an integer'):
        generate_mesh_world('/nonexistent', train=-1)
