r"""The shape basis of BIMR: every CAD model re-meshed to one topology, then PCA (Eqs. 5-6).

``mono3d-convert apollocar3d-shape-basis --root R --out basis.npz`` runs
:func:`shape_basis_from_root`.

**Re-meshing by shrink-wrap** (:func:`shrink_wrap`): the template mesh ``(V, 3)``,
``(F, 3)`` is first mapped affinely onto the model's bounding box (per axis: template
box -> model box), giving vertices ``s_i`` with vertex normals ``n_i``; then each vertex
is shrunk onto the model along its normal: a ray starts outside, at
``s_i + margin * n_i`` (``margin`` = 1/4 of the model's largest extent), runs along
``-n_i``, and the vertex goes to its *first* hit (trimesh ray casting): the outer hull,
never the interior parts of a CAD model. A ray that misses (a hole) takes the closest
surface point to ``s_i``. The result lies on the model surface and keeps the template's
faces; a model that is an axis scaling of the template is recovered exactly, one that
differs by offsets along the normals up to the offsets' tangential part.

**The basis** (``basis=``): Eq. 5 weights the basis with a softmax, so ``M_base = M_s +
sum_k w_k V_k`` with ``w >= 0``, ``sum_k w_k = 1``. With ``basis='models'`` (default, the
paper's and BAAM's choice) ``M_s`` is the mean of the re-meshed models ``X`` (M, V, 3) and
``V_k = X_k - M_s`` (K = M): the softmax then spans exactly the convex hull of the CAD
models, and a one-hot ``w`` gives model ``k`` back. With ``basis='pca'``
(:func:`pca_basis`) ``V`` (K, V, 3) holds the first ``K`` principal directions, each scaled
by its standard deviation over the models (``M_s + sum_k a_k V_k`` with ``a ~ N(0, 1)``
spans the models' spread; ``K`` defaults to ``M - 1``); a PCA basis is meant for signed
coefficients, i.e. ``BIMRHead(basis_weighting='linear')``, since a softmax over it only
reaches a small part of the shape space.

The ``.npz`` (the room's interface): ``template`` (V, 3), ``basis`` (K, V, 3), ``faces``
(F, 3) 0-indexed, ``model_vertices`` (M, V, 3), ``car_ids`` (M,), ``basis_type``
(``'models'`` / ``'pca'``), plus ``explained_variance`` (fraction of the models' total
variance per principal direction, whatever the basis: how many shape directions there are) and
``surface_distance`` (M,) (mean distance of each re-meshed model's vertices to its CAD
surface, m). All in the object frame of the poses (the ``.pkl`` x / y flip applied).
"""
import glob
import os
import os.path as osp
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import trimesh
from tqdm import tqdm

from ..checks import check_choice
from ..datasets.apollocar3d_raw import CAR_MODEL_NAMES, read_car_model

__all__ = ['BASIS_TYPES', 'build_shape_basis', 'default_template', 'load_template',
           'model_offset_basis', 'pca_basis',
           'shape_basis_from_root', 'shrink_wrap']


def default_template(subdivisions: int = 3) -> Tuple[np.ndarray, np.ndarray]:
    """An icosphere (``subdivisions=3``: 642 vertices, 1280 faces): the default template."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(sphere.vertices, dtype=np.float64), np.asarray(sphere.faces, np.int64)


def load_template(path: str) -> Tuple[np.ndarray, np.ndarray]:
    """A template mesh from ``.npz`` (keys ``template`` / ``vertices`` and ``faces``, e.g. a
    basis file or ``synthetic_world.npz``), an ApolloCar3D ``.pkl``, or any trimesh format."""
    if path.endswith('.npz'):
        with np.load(path) as data:
            key = 'template' if 'template' in data.files else 'vertices'
            if key not in data.files or 'faces' not in data.files:
                raise ValueError(f"{path}: a template .npz needs 'template' (or 'vertices') "
                                 "and 'faces'")
            return data[key].astype(np.float64), data['faces'].astype(np.int64)
    if path.endswith('.pkl'):
        return read_car_model(path)
    mesh = trimesh.load(path, force='mesh', process=False)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, np.int64)


def _box(verts: np.ndarray, where: str) -> Tuple[np.ndarray, np.ndarray]:
    lo, hi = verts.min(0), verts.max(0)
    if np.any(hi - lo <= 0):
        raise ValueError(f'{where}: the mesh is flat (bounding box extents {hi - lo})')
    return (lo + hi) / 2, hi - lo


def shrink_wrap(template: np.ndarray, template_faces: np.ndarray, model_vertices: np.ndarray,
                model_faces: np.ndarray, margin: float = 0.25, where: str = 'model'
                ) -> Tuple[np.ndarray, float]:
    """Re-mesh one model with the template's topology (module doc).

    Args:
        template: ``(V, 3)`` template vertices.
        template_faces: ``(F, 3)`` its 0-indexed faces (the result's faces).
        model_vertices: ``(V_m, 3)`` the model's vertices.
        model_faces: ``(F_m, 3)`` its 0-indexed faces.
        margin: how far outside (fraction of the model's largest extent) each ray starts.
        where: names the model in errors.

    Returns:
        tuple: the re-meshed vertices ``(V, 3)`` and their mean distance to the model's
        surface (m).
    """
    t_centre, t_size = _box(template, 'template')
    centre, size = _box(model_vertices, where)
    start = centre + (template - t_centre) * (size / t_size)
    normals = trimesh.Trimesh(start, template_faces, process=False).vertex_normals
    mesh = trimesh.Trimesh(model_vertices, model_faces, process=False)
    origins = start + margin * size.max() * normals
    hits, ray, _ = mesh.ray.intersects_location(origins, -normals, multiple_hits=True)
    along = np.einsum('ij,ij->i', hits - origins[ray], -normals[ray])
    first = np.full(len(start), np.inf)
    np.minimum.at(first, ray, along)
    out = start.copy()
    found = np.isfinite(first)
    out[found] = origins[found] - normals[found] * first[found, None]
    if not found.all():
        out[~found] = trimesh.proximity.closest_point(mesh, start[~found])[0]
    _, distance, _ = trimesh.proximity.closest_point(mesh, out)
    return out, float(np.mean(distance))


BASIS_TYPES = ('models', 'pca')


def model_offset_basis(models: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``M_s`` (V, 3) = the mean model and ``V`` (M, V, 3) = every model's offset from it.

    Under Eq. 5's softmax weights, ``M_s + w V`` is the convex combination ``w X`` of the
    models (module doc).

    Args:
        models: ``(M, V, 3)`` re-meshed models.
    """
    mean = models.mean(0)
    return mean, models - mean


def pca_basis(models: np.ndarray, num_components: Optional[int] = None
              ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M_s`` (V, 3), ``V`` (K, V, 3) (directions times their std), explained variance (K,).

    Args:
        models: ``(M, V, 3)`` re-meshed models.
        num_components: ``K`` (default ``M - 1``), at most ``min(M, 3 V)``.
    """
    m = len(models)
    flat = models.reshape(m, -1)
    mean = flat.mean(0)
    k = max(m - 1, 1) if num_components is None else int(num_components)
    if not 1 <= k <= min(m, flat.shape[1]):
        raise ValueError(f'pca_basis: num_components must be in [1, {min(m, flat.shape[1])}] '
                         f'for {m} models, got {num_components}')
    _, sing, vt = np.linalg.svd(flat - mean, full_matrices=False)
    var = sing ** 2 / m
    total = var.sum()
    explained = var[:k] / total if total > 0 else np.zeros(k)
    basis = vt[:k] * np.sqrt(var[:k])[:, None]
    return mean.reshape(-1, 3), basis.reshape(k, -1, 3), explained


def build_shape_basis(models: Sequence[Tuple[int, np.ndarray, np.ndarray]],
                      template: Tuple[np.ndarray, np.ndarray],
                      num_components: Optional[int] = None, progress: bool = True,
                      names: Optional[Sequence[str]] = None,
                      basis: str = 'models') -> Dict[str, np.ndarray]:
    """Shrink-wrap every model, then build the basis (module doc).

    Args:
        models: ``[(car_id, vertices (V_m, 3), faces (F_m, 3) 0-indexed), ...]``.
        template: ``(vertices (V, 3), faces (F, 3))``.
        num_components: ``K`` of :func:`pca_basis` (``basis='pca'`` only).
        progress: show a progress bar.
        names: names of the models for errors (default ``car <id>``).
        basis: ``'models'`` (:func:`model_offset_basis`, default) or ``'pca'``.

    Returns:
        dict: the arrays of the ``.npz`` (module doc).
    """
    if not models:
        raise ValueError('build_shape_basis: no car models given')
    check_choice('basis', basis, BASIS_TYPES, 'build_shape_basis')
    if basis == 'models' and num_components is not None:
        raise ValueError("build_shape_basis: num_components applies to basis='pca' only "
                         '(the models basis has one direction per model)')
    t_verts, t_faces = template
    remeshed, dist = [], []
    for i, (car_id, verts, faces) in enumerate(tqdm(models, desc='shrink-wrap', unit='model',
                                                    disable=not progress)):
        where = names[i] if names is not None else f'car {car_id}'
        out, d = shrink_wrap(t_verts, t_faces, verts, faces, where=where)
        remeshed.append(out)
        dist.append(d)
    remeshed = np.stack(remeshed)
    if basis == 'models':
        mean, directions = model_offset_basis(remeshed)
        explained = pca_basis(remeshed)[2]
    else:
        mean, directions, explained = pca_basis(remeshed, num_components)
    return dict(template=mean, basis=directions, basis_type=np.array(basis),
                faces=np.asarray(t_faces, np.int64),
                model_vertices=remeshed,
                car_ids=np.array([m[0] for m in models], dtype=np.int64),
                explained_variance=explained, surface_distance=np.array(dist))


def shape_basis_from_root(root: str, out_file: str, template: Optional[str] = None,
                          subdivisions: int = 3, num_components: Optional[int] = None,
                          flip_xy: bool = True, progress: bool = True,
                          basis: str = 'models') -> Dict[str, np.ndarray]:
    """Build the basis of every ``<root>/car_models/*.pkl`` of ApolloCar3D's table, write it.

    Args:
        root: dataset root.
        out_file: the ``.npz`` to write.
        template: a template mesh file (:func:`load_template`); default an icosphere of
            ``subdivisions``.
        subdivisions: of the default template.
        num_components: ``K`` of ``basis='pca'`` (default ``M - 1``).
        flip_xy: the official ``.pkl`` x / y flip.
        progress: show a progress bar.
        basis: ``'models'`` (default) or ``'pca'`` (module doc).
    """
    known = {name: k for k, name in enumerate(CAR_MODEL_NAMES)}
    paths = sorted(glob.glob(osp.join(root, 'car_models', '*.pkl')))
    unknown = [p for p in paths if osp.splitext(osp.basename(p))[0] not in known]
    if unknown:
        raise ValueError(f'{unknown[0]}: not an ApolloCar3D model name (car_models.py table)')
    if not paths:
        raise ValueError(f'{osp.join(root, "car_models")}: no .pkl car models found')
    paths.sort(key=lambda p: known[osp.splitext(osp.basename(p))[0]])
    models = [(known[osp.splitext(osp.basename(p))[0]], *read_car_model(p, flip_xy))
              for p in paths]
    tmpl = load_template(template) if template else default_template(subdivisions)
    result = build_shape_basis(models, tmpl, num_components, progress, names=paths,
                               basis=basis)
    os.makedirs(osp.dirname(osp.abspath(out_file)), exist_ok=True)
    np.savez(out_file, **result)
    return result
