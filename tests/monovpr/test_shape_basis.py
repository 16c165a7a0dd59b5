"""Shape basis: shrink-wrap re-meshing and PCA on the synthetic world's known deformations."""
import numpy as np
import pytest
import trimesh

from mono3d_plugins.monovpr.shape_basis import (
    default_template,
    pca_basis,
    shape_basis_from_root,
    shrink_wrap,
)
from mono3d_plugins.synthetic.mesh_world import (
    car_template,
    generate_mesh_world,
    load_world_shapes,
)


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('shape_world'))
    generate_mesh_world(root, train=1, val=0, seed=5, num_models=10, progress=False)
    return root, load_world_shapes(root)


def reconstruct(models, k):
    """Least-squares fit of every model in the first k PCA directions."""
    mean, basis, _ = pca_basis(models, k)
    flat = models.reshape(len(models), -1) - mean.reshape(-1)
    coef, *_ = np.linalg.lstsq(basis.reshape(k, -1).T, flat.T, rcond=None)
    return mean + (basis.reshape(k, -1).T @ coef).T.reshape(models.shape)


def test_remeshed_models_reproduce_the_true_vertices(world, tmp_path):
    """Template = the world's (general ray-casting path): per-vertex error < 3 mm, PCA
    with the K = 5 true directions reproduces them, K = 4 does not."""
    root, gt = world
    out = str(tmp_path / 'basis.npz')
    res = shape_basis_from_root(root, out, template=f'{root}/synthetic_world.npz',
                                progress=False)
    assert res['model_vertices'].shape == gt['model_vertices'].shape
    np.testing.assert_array_equal(res['car_ids'], gt['car_ids'])
    np.testing.assert_array_equal(res['faces'], gt['faces'])
    err = np.linalg.norm(res['model_vertices'] - gt['model_vertices'], axis=-1)
    assert err.mean() < 5e-4 and err.max() < 5e-3
    assert res['surface_distance'].max() < 1e-9
    err5 = np.linalg.norm(reconstruct(res['model_vertices'], 5) - gt['model_vertices'], axis=-1)
    err4 = np.linalg.norm(reconstruct(res['model_vertices'], 4) - gt['model_vertices'], axis=-1)
    assert err5.mean() < 5e-4 and err5.max() < 5e-3
    assert err4.mean() > 2e-3
    assert res['explained_variance'][:5].sum() > 0.9999
    assert res['explained_variance'][5] < 1e-4
    # the file holds the room's interface
    with np.load(out) as data:
        assert {'template', 'basis', 'faces', 'model_vertices', 'car_ids'} <= set(data.files)
        assert data['basis'].shape == (9, 642, 3) and data['template'].shape == (642, 3)
        np.testing.assert_allclose(data['template'], res['model_vertices'].mean(0))


def test_default_template_spans_the_same_shape_space(world, tmp_path):
    """An icosphere of another topology: on the surfaces, and still a 5-dimensional space."""
    root, gt = world
    res = shape_basis_from_root(root, str(tmp_path / 'b.npz'), subdivisions=2,
                                num_components=6, progress=False)
    assert res['model_vertices'].shape == (10, 162, 3) and res['faces'].shape == (320, 3)
    assert res['surface_distance'].max() < 1e-9
    assert res['explained_variance'][5] < 1e-3
    err5 = np.linalg.norm(reconstruct(res['model_vertices'], 5) - res['model_vertices'], axis=-1)
    assert err5.max() < 0.01
    assert trimesh.Trimesh(res['model_vertices'][0], res['faces']).is_watertight


def test_scaled_template_is_recovered_exactly():
    verts, faces = car_template(subdivisions=2)
    model = verts * [1.1, 0.9, 1.2] + [0.0, 0.3, -0.2]
    out, dist = shrink_wrap(verts, faces, model, faces)
    np.testing.assert_allclose(out, model, atol=1e-9)
    assert dist < 1e-9


def test_interior_parts_and_holes():
    """The first hit from outside is the outer hull (a seat inside changes nothing); a ray
    through a hole falls back to the closest surface point."""
    verts, faces = car_template(subdivisions=2)
    seat = verts * 0.3
    with_seat = np.concatenate([verts, seat]), np.concatenate([faces, faces + len(verts)])
    out, _ = shrink_wrap(verts, faces, *with_seat)
    np.testing.assert_allclose(out, verts, atol=1e-9)
    holed = faces[np.abs(verts[faces].mean(1)[:, 2]) < 1.5]      # both ends removed
    out, dist = shrink_wrap(verts, faces, verts, holed)
    assert dist < 1e-9
    assert np.isfinite(out).all()


def test_bad_input():
    verts, faces = default_template(1)
    with pytest.raises(ValueError, match='car 7: the mesh is flat'):
        shrink_wrap(verts, faces, verts * [1, 0, 1], faces, where='car 7')
    with pytest.raises(ValueError, match=r'num_components must be in \[1, 3\]'):
        pca_basis(np.zeros((3, 4, 3)), 4)
