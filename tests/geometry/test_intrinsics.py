import numpy as np
import pytest

from mono3d_plugins.geometry import CameraInputError, check_cam2img, to_4x4

K = [[721.5, 0.0, 609.6], [0.0, 721.5, 172.9], [0.0, 0.0, 1.0]]


def test_check_cam2img_accepts_all_mmdet3d_shapes():
    for mat in (K, to_4x4(K)[:3], to_4x4(K)):
        out = check_cam2img(mat)
        assert out.dtype == np.float64
        assert out[0, 0] == 721.5 and out[1, 2] == 172.9


@pytest.mark.parametrize('bad, message', [
    (None, 'key cam2img is missing'),
    ([[1.0, 2.0]], 'must be 3x3'),
    ([[np.nan, 0, 1], [0, 1, 1], [0, 0, 1]], 'non-finite'),
    ([[0.0, 0, 1], [0, 700, 1], [0, 0, 1]], 'non-positive focal length'),
    ([[700.0, 0, 1], [0, -700, 1], [0, 0, 1]], 'non-positive focal length'),
])
def test_check_cam2img_names_sample_and_key(bad, message):
    with pytest.raises(CameraInputError, match=message) as err:
        check_cam2img(bad, where='infos.pkl sample 7')
    assert 'infos.pkl sample 7' in str(err.value)


def test_to_4x4_keeps_projection():
    P = np.arange(12, dtype=float).reshape(3, 4)
    out = to_4x4(P)
    assert np.array_equal(out[:3], P) and np.array_equal(out[3], [0, 0, 0, 1])
