r"""Exact triangle-mesh rasterisation: silhouettes and a z-buffered depth / face-index render.

Pure numpy (torch inputs are accepted and read as float64 arrays), vectorised over the
faces: every triangle's bounding box of pixel centres is enumerated at once, the centres
are tested against the three edges, and the nearest surface per pixel is kept.

**Pixel rule** (the package's convention, :mod:`mono3d_plugins.geometry.projection`):
pixel ``(i, j)`` (array index ``[j, i]``) is covered by a triangle when its centre
``(i + 0.5, j + 0.5)`` lies inside the *closed* projected triangle (on an edge counts, so
the union over a watertight mesh has no cracks along shared edges). A silhouette is the
union over the faces: the exact polygon fill of the projected mesh, sampled at pixel
centres. Degenerate (zero-area) projected triangles cover nothing.

**Projection**: ``cam2img`` is a 3x3 ``K`` or a 3x4 / 4x4 ``P`` (padded to 4x4 as mmdet3d
does); with its rows ``p_1, p_2, p_3``, ``(u, v) = (p_1 . X~, p_2 . X~) / w`` and the
projective depth ``w = p_3 . X~`` (the camera ``z`` for a ``K``). Depth maps hold ``w``,
interpolated perspective-correctly (``1 / w`` is affine in the image plane).

**Faces behind the camera**: every triangle is clipped in 3D against the near plane
``w = near`` before projection (the one-plane Sutherland-Hodgman step: a triangle with
one vertex in front becomes the smaller triangle in front, one with two becomes a
quadrilateral = two triangles, one with none is dropped). So a face crossing the image
plane rasterises exactly its part in front of the camera, and a point behind the camera
never projects through the origin into the image (the sign flip a plain division would
give).

Functions: :func:`rasterize_meshes` (several meshes in one z-buffer: the depth, the mesh
and the face seen at every pixel; the visible part of each mesh is ``mesh_index == k``),
:func:`rasterize_mesh` (one mesh), :func:`mesh_silhouette` (coverage only, no z-buffer:
the full silhouette, occluded or not).
"""
from typing import NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from .intrinsics import check_cam2img, to_4x4

__all__ = ['MeshRaster', 'clip_project_faces', 'mesh_silhouette', 'rasterize_mesh',
           'rasterize_meshes']

ArrayLike = Union[np.ndarray, torch.Tensor, Sequence]
#: default near plane (projective depth, metres for a ``K``)
NEAR = 1e-3
#: candidate pixels tested per vectorised chunk (bounds the memory to ~100 MB)
_CHUNK = 2_000_000


class MeshRaster(NamedTuple):
    """A z-buffered render of ``H x W`` pixels.

    Attributes:
        depth: ``(H, W)`` float64 projective depth ``w`` of the nearest surface, ``inf``
            where no face covers the pixel.
        mesh_index: ``(H, W)`` int64 index of the mesh seen, ``-1`` where empty.
        face_index: ``(H, W)`` int64 index of the face seen (into that mesh's faces),
            ``-1`` where empty.
    """

    depth: np.ndarray
    mesh_index: np.ndarray
    face_index: np.ndarray


def _as_array(x: ArrayLike, dtype) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def _check_mesh(vertices: np.ndarray, faces: np.ndarray, where: str) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f'{where}: vertices must have shape (V, 3), got {vertices.shape}')
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f'{where}: faces must have shape (F, 3), got {faces.shape}')
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f'{where}: face indices must be in [0, {len(vertices) - 1}] '
                         f'(0-indexed), got [{faces.min()}, {faces.max()}]')
    if not np.isfinite(vertices).all():
        raise ValueError(f'{where}: vertices have non-finite entries')


def clip_project_faces(vertices: ArrayLike, faces: ArrayLike, cam2img: ArrayLike,
                       near: float = NEAR, where: str = 'mesh'
                       ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip the faces against the near plane ``w = near`` and project them.

    Args:
        vertices: ``(V, 3)`` camera-frame vertices.
        faces: ``(F, 3)`` 0-indexed vertex indices.
        cam2img: 3x3 / 3x4 / 4x4 projection.
        near: the near plane, ``> 0``.
        where: names the mesh in error messages.

    Returns:
        tuple: ``uv`` ``(T, 3, 2)`` projected triangles, ``w`` ``(T, 3)`` their projective
        depths (all ``>= near``), ``face`` ``(T,)`` the source face of each (a clipped
        face gives one or two triangles).
    """
    verts = _as_array(vertices, np.float64)
    faces = _as_array(faces, np.int64)
    _check_mesh(verts, faces, where)
    if near <= 0:
        raise ValueError(f'{where}: near must be > 0, got {near}')
    proj = to_4x4(check_cam2img(cam2img, where=where))[:3]
    hom = np.concatenate([verts, np.ones((len(verts), 1))], axis=1) @ proj.T   # (V, 3)
    tri = hom[faces]                                                            # (F, 3, 3)
    front = tri[..., 2] >= near
    n_front = front.sum(1)
    face_ids = np.arange(len(faces))
    parts = [(tri[n_front == 3], face_ids[n_front == 3])]

    def cut(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The point of segment a -> b on the plane w = near (a, b on opposite sides)."""
        s = (near - a[:, 2]) / (b[:, 2] - a[:, 2])
        p = a + s[:, None] * (b - a)
        p[:, 2] = near
        return p

    for count in (1, 2):
        sel = n_front == count
        if not sel.any():
            continue
        t, f = tri[sel], front[sel]
        # roll each triangle so that its odd vertex (the lone one in front for count 1,
        # the lone one behind for count 2) comes first; rolling keeps the winding
        odd = np.argmax(f if count == 1 else ~f, axis=1)
        order = (odd[:, None] + np.arange(3)[None]) % 3
        t = np.take_along_axis(t, order[..., None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        ab, ac = cut(a, b), cut(a, c)
        if count == 1:
            parts.append((np.stack([a, ab, ac], axis=1), face_ids[sel]))
        else:
            parts.append((np.stack([ab, b, c], axis=1), face_ids[sel]))
            parts.append((np.stack([ab, c, ac], axis=1), face_ids[sel]))
    tri = np.concatenate([p[0] for p in parts])
    face = np.concatenate([p[1] for p in parts])
    w = tri[..., 2]
    return tri[..., :2] / w[..., None], w, face


def _edge(s: np.ndarray, e: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Twice the signed area of (s, e, p): > 0 when p is left of s -> e (rows of (N, 2))."""
    return (e[:, 0] - s[:, 0]) * (p[:, 1] - s[:, 1]) - (e[:, 1] - s[:, 1]) * (p[:, 0] - s[:, 0])


def _covered(uv: np.ndarray, image_size: Tuple[int, int]):
    """Yield, chunk by chunk, (triangle, pixel row, column, barycentrics) of covered centres."""
    height, width = image_size
    area = ((uv[:, 1, 0] - uv[:, 0, 0]) * (uv[:, 2, 1] - uv[:, 0, 1])
            - (uv[:, 1, 1] - uv[:, 0, 1]) * (uv[:, 2, 0] - uv[:, 0, 0]))
    lo, hi = uv.min(1), uv.max(1)
    # pixel centres i + 0.5 in [lo, hi]  <=>  i in [ceil(lo - 0.5), floor(hi - 0.5)]
    x0 = np.clip(np.ceil(lo[:, 0] - 0.5), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(hi[:, 0] - 0.5), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(lo[:, 1] - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(hi[:, 1] - 0.5), -1, height - 1).astype(np.int64)
    nx, ny = np.maximum(x1 - x0 + 1, 0), np.maximum(y1 - y0 + 1, 0)
    keep = np.flatnonzero((nx * ny > 0) & (area != 0) & np.isfinite(area))
    counts = (nx * ny)[keep]
    ends = np.cumsum(counts)
    start = 0
    while start < len(keep):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + _CHUNK, 'right'))
        stop = max(stop, start + 1)
        tri = np.repeat(keep[start:stop], counts[start:stop])
        base = (ends[start - 1] if start else 0)
        offset = np.arange(base, ends[stop - 1]) - np.repeat(ends[start:stop] - counts[start:stop],
                                                              counts[start:stop])
        col = x0[tri] + offset % nx[tri]
        row = y0[tri] + offset // nx[tri]
        p = np.stack([col + 0.5, row + 0.5], axis=1)
        a, b, c = uv[tri, 0], uv[tri, 1], uv[tri, 2]
        # barycentrics (signed areas over the signed triangle area: all >= 0 inside,
        # whatever the winding)
        bary = np.stack([_edge(b, c, p), _edge(c, a, p), _edge(a, b, p)], axis=1) / area[tri, None]
        inside = (bary >= 0).all(1)
        yield tri[inside], row[inside], col[inside], bary[inside]
        start = stop


def rasterize_meshes(meshes: Sequence[Tuple[ArrayLike, ArrayLike]], cam2img: ArrayLike,
                     image_size: Tuple[int, int], near: float = NEAR,
                     names: Optional[Sequence[str]] = None) -> MeshRaster:
    """Z-buffered render of several meshes (occlusion between them included).

    Args:
        meshes: ``[(vertices (V_k, 3) camera frame, faces (F_k, 3) 0-indexed), ...]``.
        cam2img: 3x3 / 3x4 / 4x4 projection to pixel coordinates of ``image_size``.
        image_size: ``(H, W)``.
        near: near plane (see the module doc).
        names: optional names of the meshes for error messages.

    Returns:
        MeshRaster: per pixel, the depth ``w`` of the nearest face, its mesh and face.
    """
    height, width = (int(s) for s in image_size)
    depth = np.full(height * width, np.inf)
    mesh_index = np.full(height * width, -1, dtype=np.int64)
    face_index = np.full(height * width, -1, dtype=np.int64)
    for k, (verts, faces) in enumerate(meshes):
        where = names[k] if names is not None else f'mesh {k}'
        uv, w, face = clip_project_faces(verts, faces, cam2img, near, where)
        for tri, row, col, bary in _covered(uv, (height, width)):
            z = 1.0 / (bary / w[tri]).sum(1)
            pix = row * width + col
            order = np.lexsort((z, pix))
            pix, z, tri = pix[order], z[order], tri[order]
            first = np.ones(len(pix), dtype=bool)
            first[1:] = pix[1:] != pix[:-1]
            pix, z, tri = pix[first], z[first], tri[first]
            better = z < depth[pix]
            pix, z, tri = pix[better], z[better], tri[better]
            depth[pix] = z
            mesh_index[pix] = k
            face_index[pix] = face[tri]
    shape = (height, width)
    return MeshRaster(depth.reshape(shape), mesh_index.reshape(shape), face_index.reshape(shape))


def rasterize_mesh(vertices: ArrayLike, faces: ArrayLike, cam2img: ArrayLike,
                   image_size: Tuple[int, int], near: float = NEAR) -> MeshRaster:
    """Z-buffered depth / face-index render of one mesh (see :func:`rasterize_meshes`)."""
    return rasterize_meshes([(vertices, faces)], cam2img, image_size, near)


def mesh_silhouette(vertices: ArrayLike, faces: ArrayLike, cam2img: ArrayLike,
                    image_size: Tuple[int, int], near: float = NEAR) -> np.ndarray:
    """``(H, W)`` bool: pixel centres inside any projected (near-clipped) face.

    Args:
        vertices: ``(V, 3)`` camera-frame vertices.
        faces: ``(F, 3)`` 0-indexed faces.
        cam2img: 3x3 / 3x4 / 4x4 projection.
        image_size: ``(H, W)``.
        near: near plane (see the module doc).
    """
    height, width = (int(s) for s in image_size)
    mask = np.zeros(height * width, dtype=bool)
    uv, _, _ = clip_project_faces(vertices, faces, cam2img, near)
    for _, row, col, _ in _covered(uv, (height, width)):
        mask[row * width + col] = True
    return mask.reshape(height, width)
