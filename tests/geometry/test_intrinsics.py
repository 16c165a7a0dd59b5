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


def test_sample_name_is_one_format_for_every_holder():
    from types import SimpleNamespace

    from mono3d_plugins.geometry import sample_name
    meta = dict(sample_idx=3, img_path='a/000003.png')
    assert sample_name(meta) == "sample_idx=3, img_path='a/000003.png'"
    assert sample_name(SimpleNamespace(metainfo=meta)) == sample_name(meta)  # a data sample
    assert sample_name(dict(sample_idx='000123')) == 'sample_idx=000123'
    # pipeline results before LoadImageFromFileMono3D: the path of the (first) image
    assert sample_name(dict(images=dict(CAM2=dict(img_path='b.png')))) == "img_path='b.png'"
    assert sample_name(meta, 1) == "batch sample 1 (sample_idx=3, img_path='a/000003.png')"
    assert sample_name({}) == 'a sample without sample_idx / img_path'
    assert sample_name('cams') == 'cams' and sample_name('cams', (1, 0)) == 'cams[1, 0]'
    assert sample_name('cams', 2) == 'cams[2]'


@pytest.mark.parametrize('lib', ['numpy', 'torch'])
def test_batched_check_names_the_element_and_key(lib):
    import torch

    from mono3d_plugins.geometry import check_cam2img_batch
    cams = np.tile(np.asarray(K), (2, 3, 1, 1))
    check_cam2img_batch(cams, 'cams')
    cams[1, 2, 1, 1] = -1.0
    cams[1, 0, 0, 0] = np.inf
    if lib == 'torch':
        cams = torch.from_numpy(cams)
    with pytest.raises(CameraInputError, match=r'^cams\[1, 0\]: K has non-finite entries'):
        check_cam2img_batch(cams, 'cams', key='K')
    with pytest.raises(CameraInputError, match=r'^cams\[1, 1\]: cam2img has a non-positive'):
        check_cam2img_batch(cams[:, 1:], 'cams')
    with pytest.raises(CameraInputError, match=r'^infos.pkl sample 7: K must be 3x3'):
        check_cam2img_batch(cams[..., :2, :], 'infos.pkl sample 7', key='K')


def test_to_4x4_pads_batches():
    batch = np.stack([np.asarray(K), 2 * np.asarray(K)])
    out = to_4x4(batch)
    assert out.shape == (2, 4, 4)
    for i in range(2):
        np.testing.assert_array_equal(out[i], to_4x4(batch[i]))
