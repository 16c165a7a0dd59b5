r"""Shape similarity of two meshes: mean silhouette IoU over N rendered views (MonoVPR A3DP).

MonoVPR (Sec. "Dataset and Metric"): "a predicted mesh is rendered into 100 views to compute
the mean IoU (mIoU) with the ground truth masks". The paper does not give the views; ours:

- **views**: ``N`` (default 100) rotations drawn uniformly from SO(3) (unit quaternions from
  normalised 4D standard normal draws of ``numpy.random.default_rng(seed)``, default seed 0),
  so every direction and in-plane roll is equally likely and the set is reproducible;
- **camera**: view ``k`` renders ``R_k v + (0, 0, distance)`` (object-frame vertices ``v``)
  with the pinhole ``K = [[f, 0, s/2], [0, f, s/2], [0, 0, 1]]``, ``f = (s/2) distance /
  radius``, on an ``s x s`` image: a sphere of ``radius`` metres (default 3 m, a car's half
  length plus margin) about the object origin fills the image at ``distance`` (default 10 m);
  both meshes of a pair see the same cameras;
- **silhouettes**: the exact polygon fill of :func:`mono3d_plugins.geometry.mesh_raster.
  mesh_silhouette` (pixel centres inside a projected face);
- **IoU**: ``|A_k & B_k| / |A_k | B_k|`` per view, averaged over the views; a view where
  both silhouettes are empty counts as 1 (identical).

A mesh's ``N`` silhouettes are rendered once (:meth:`SilhouetteViews.render`, bit-packed)
and compared with any number of others (:func:`packed_iou`), so a (D, G) matrix costs
``D + G`` renders.
"""
from typing import Optional, Union

import numpy as np
import torch

from ..geometry.mesh_raster import mesh_silhouette
from ..geometry.rotations import quaternion_to_matrix

__all__ = ['SilhouetteViews', 'packed_iou', 'view_rotations']

#: popcount of every byte value
_BYTE_BITS = np.unpackbits(np.arange(256, dtype=np.uint8)[:, None], axis=1).sum(1)


def view_rotations(num_views: int = 100, seed: int = 0) -> np.ndarray:
    """``(N, 3, 3)`` rotations uniform on SO(3), reproducible from ``seed`` (module doc)."""
    if num_views < 1:
        raise ValueError(f'view_rotations: num_views must be >= 1, got {num_views}')
    quat = np.random.default_rng(seed).standard_normal((num_views, 4))
    return quaternion_to_matrix(torch.from_numpy(quat)).numpy()


def packed_iou(masks_a: np.ndarray, masks_b: np.ndarray) -> np.ndarray:
    """Mean IoU over views of bit-packed silhouettes.

    Args:
        masks_a: ``(..., N, B)`` uint8, :meth:`SilhouetteViews.render` output(s).
        masks_b: broadcastable against ``masks_a``.

    Returns:
        np.ndarray: ``(...)`` mean over the ``N`` views of ``|A & B| / |A | B|`` (1 for a
        view where both are empty).
    """
    inter = _BYTE_BITS[masks_a & masks_b].sum(-1)
    union = _BYTE_BITS[masks_a | masks_b].sum(-1)
    iou = np.where(union > 0, inter / np.maximum(union, 1), 1.0)
    return iou.mean(-1)


class SilhouetteViews:
    """The N cameras of the shape similarity and the renders of meshes of one topology.

    Args:
        faces: ``(F, 3)`` 0-indexed faces shared by every mesh rendered.
        num_views (int): ``N`` (the paper: 100).
        image_size (int): ``s``, silhouettes are ``s x s``.
        distance (float): Camera distance from the object origin (m).
        radius (float): Radius (m) about the origin that fills the image.
        seed (int): Seed of the view rotations.
        rotations (array, optional): ``(N, 3, 3)`` explicit view rotations instead of the
            sampled ones (``num_views`` and ``seed`` are then unused).
    """

    def __init__(self, faces: Union[np.ndarray, torch.Tensor], num_views: int = 100,
                 image_size: int = 128, distance: float = 10.0, radius: float = 3.0,
                 seed: int = 0, rotations: Optional[np.ndarray] = None):
        if isinstance(faces, torch.Tensor):
            faces = faces.detach().cpu().numpy()
        self.faces = np.asarray(faces, dtype=np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise ValueError(f'SilhouetteViews: faces must have shape (F, 3) with F > 0, '
                             f'got {self.faces.shape}')
        if not 0 < radius < distance:
            raise ValueError(f'SilhouetteViews: need 0 < radius < distance, got radius {radius}, '
                             f'distance {distance}')
        if rotations is None:
            self.rotations = view_rotations(num_views, seed)
        else:
            self.rotations = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
        self.image_size = int(image_size)
        self.distance = float(distance)
        half = self.image_size / 2
        focal = half * distance / radius
        self.cam2img = np.array([[focal, 0.0, half], [0.0, focal, half], [0.0, 0.0, 1.0]])

    @property
    def num_views(self) -> int:
        return len(self.rotations)

    def render(self, vertices: Union[np.ndarray, torch.Tensor]) -> np.ndarray:
        """``(N, ceil(s * s / 8))`` uint8: the mesh's silhouette in every view, bit-packed.

        Args:
            vertices: ``(V, 3)`` object-frame vertices (metres).
        """
        if isinstance(vertices, torch.Tensor):
            vertices = vertices.detach().cpu().numpy()
        verts = np.asarray(vertices, dtype=np.float64)
        if verts.ndim != 2 or verts.shape[1] != 3:
            raise ValueError(f'SilhouetteViews.render: vertices must have shape (V, 3), '
                             f'got {verts.shape}')
        posed = np.einsum('nij,vj->nvi', self.rotations, verts)
        posed[..., 2] += self.distance
        size = (self.image_size, self.image_size)
        return np.stack([np.packbits(mesh_silhouette(p, self.faces, self.cam2img, size))
                         for p in posed])

    def iou(self, vertices_a, vertices_b) -> float:
        """Mean silhouette IoU of two meshes over the views."""
        return float(packed_iou(self.render(vertices_a), self.render(vertices_b)))
