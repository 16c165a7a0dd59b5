"""ApolloCar3D raw layout IO: the official conventions and named errors on bad files."""
import json
import pickle

import numpy as np
import pytest

from mono3d_plugins.datasets.apollocar3d_raw import (
    APOLLO_CAMERA,
    CAR_MODEL_NAMES,
    ApolloCar3DFormatError,
    camera_matrix,
    read_camera,
    read_car_model,
    read_car_poses,
    read_split,
    write_car_model,
    write_car_poses,
)


def test_table_and_camera_constants():
    assert len(CAR_MODEL_NAMES) == 79 and len(set(CAR_MODEL_NAMES)) == 79
    assert CAR_MODEL_NAMES[0] == 'baojun-310-2017' and CAR_MODEL_NAMES[78] == \
        'dongfeng-fengxing-SX6'
    k = camera_matrix(APOLLO_CAMERA)
    np.testing.assert_allclose(k[:2, 2], [1686.23787612802, 1354.98486439791])


def test_camera_json_optional(tmp_path):
    assert read_camera(str(tmp_path)) == APOLLO_CAMERA
    (tmp_path / 'camera.json').write_text(json.dumps(dict(fx=1.0, fy=1.0, cx=2.0, cy=2.0,
                                                          width=4, height=0)))
    with pytest.raises(ApolloCar3DFormatError, match=r"camera.json: \['height'\] must be"):
        read_camera(str(tmp_path))


def test_car_model_flip_and_one_indexed_faces(tmp_path):
    path = str(tmp_path / 'car.pkl')
    verts = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 10.0]])
    write_car_model(path, verts, np.array([[0, 1, 2]]))
    with open(path, 'rb') as f:
        raw = pickle.load(f)
    # as the real files: x, y negated, faces 1-indexed
    np.testing.assert_array_equal(raw['vertices'], verts * [-1, -1, 1])
    np.testing.assert_array_equal(raw['faces'], [[1, 2, 3]])
    got_v, got_f = read_car_model(path)
    np.testing.assert_array_equal(got_v, verts)
    np.testing.assert_array_equal(got_f, [[0, 1, 2]])
    np.testing.assert_array_equal(read_car_model(path, flip_xy=False)[0], raw['vertices'])


@pytest.mark.parametrize('faces, match', [
    ([[0, 1, 2]], r'bad.pkl: face indices must be 1-indexed in \[1, 3\]'),
    ([[1, 2, 4]], r'bad.pkl: face indices must be 1-indexed in \[1, 3\] \(V = 3\), got \[1, 4\]'),
    ([[1, 2]], 'faces must have shape'),
])
def test_bad_car_models_name_the_file(tmp_path, faces, match):
    path = tmp_path / 'bad.pkl'
    with open(path, 'wb') as f:
        pickle.dump({'vertices': np.zeros((3, 3)), 'faces': np.array(faces)}, f)
    with pytest.raises(ApolloCar3DFormatError, match=match):
        read_car_model(str(path))


def test_car_poses_and_named_errors(tmp_path):
    path = tmp_path / 'img.json'
    write_car_poses(str(path), [dict(car_id=5, pose=np.arange(6.0), area=10)])
    cars = read_car_poses(str(path), known_ids=[5])
    assert cars[0]['car_id'] == 5 and cars[0]['area'] == 10
    np.testing.assert_array_equal(cars[0]['pose'], np.arange(6.0))
    with pytest.raises(ApolloCar3DFormatError,
                       match=r'img.json: entry 0 refers to unknown car_id 5 '
                             r'\(changanbenben.pkl is not among the car models\)'):
        read_car_poses(str(path), known_ids=[1, 2])
    for bad, match in (([{'car_id': 79, 'pose': [0] * 6}], 'car_id 79, not an ApolloCar3D'),
                       ([{'car_id': 1, 'pose': [0] * 5}], 'entry 0 pose must be 6 finite'),
                       ([{'pose': [0] * 6}], "entry 0 needs 'car_id'"),
                       ({'car_id': 1}, 'must be a json list')):
        path.write_text(json.dumps(bad))
        with pytest.raises(ApolloCar3DFormatError, match=match):
            read_car_poses(str(path))
    path.write_text('[]')
    assert read_car_poses(str(path)) == []


def test_split_names(tmp_path):
    path = tmp_path / 'train.txt'
    path.write_text('a.jpg\n\nb\n')
    assert read_split(str(path)) == ['a', 'b']
    with pytest.raises(ApolloCar3DFormatError, match='val.txt: split file does not exist'):
        read_split(str(tmp_path / 'val.txt'))
