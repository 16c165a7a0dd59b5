"""ApolloCar3D raw layout -> mmengine infos; boxes and masks rendered from the posed CAD models.

``mono3d-convert apollocar3d --root R --out O`` (:mod:`mono3d_plugins.cli.convert`) runs
:func:`convert_apollocar3d`. For every image of a split it reads ``car_poses/<name>.json``,
poses each car's CAD model (``R(roll, pitch, yaw) v + t``,
:func:`~mono3d_plugins.geometry.rotations.pose_vertices`) and renders all cars of the image
into one z-buffer (:func:`~mono3d_plugins.geometry.mesh_raster.rasterize_meshes`), so that:

- ``mask`` (COCO RLE, ``counts`` a str) is the *visible* part of the car: the pixels whose
  nearest surface is that car (occlusion by the other cars of the image included);
- ``bbox`` ``[x1, y1, x2, y2]`` is the tight box of that visible mask in the package's pixel
  convention (pixel ``i`` spans ``[i, i + 1)``: ``x2 = last column + 1``), COCO's
  convention (the box of what is seen) and the one the mask head is trained with;
- ``area`` is the visible pixel count, ``visible_rate`` = visible / full silhouette
  (as the official ``LabelResaver`` writes them);
- a car with fewer than ``min_visible_px`` visible pixels (fully occluded or outside the
  image) keeps its 3D annotation with ``ignore_flag = 1`` and the box of its full
  silhouette in the image (zeros when none): mmdet's ``PackDetInputs`` moves it to
  ``ignored_instances``, and the metric still sees it.

Each info item: ``img_path`` (``<name>.jpg``, relative to ``images/``), ``img_id``,
``height``, ``width``, ``cam2img`` (3x3, ``camera.json`` or ApolloCar3D's camera 5),
``instances`` = list of dict(bbox, bbox_label=0, mask, ignore_flag, car_id,
rotation=[roll, pitch, yaw], translation=[x, y, z], area, visible_rate). An image without
cars gives an item with no instances. Output: ``<out>/apollocar3d_infos_<split>.pkl``
(``dict(metainfo=..., data_list=...)``). The split files default to ``split/train.txt`` and
``split/val.txt`` (ApolloCar3D: the 4077 / 200 lists of BAAM); bad input raises
:class:`~mono3d_plugins.datasets.apollocar3d_raw.ApolloCar3DFormatError` naming the file.
"""
import os
import os.path as osp
import time
from typing import Dict, List, Optional, Tuple

import numpy as np
import torch
from mmengine.fileio import dump
from pycocotools import mask as mask_utils
from tqdm import tqdm

from ..datasets.apollocar3d_raw import (
    CAR_MODEL_NAMES,
    ApolloCar3DFormatError,
    camera_matrix,
    car_model_path,
    read_camera,
    read_car_model,
    read_car_poses,
    read_split,
)
from ..geometry.mesh_raster import mesh_silhouette, rasterize_meshes
from ..geometry.rotations import pose_vertices

__all__ = ['CarModelLibrary', 'DEFAULT_SPLITS', 'annotate_image', 'convert_apollocar3d',
           'mask_box']

#: split name -> split file (relative to the root)
DEFAULT_SPLITS = {'train': 'split/train.txt', 'val': 'split/val.txt'}
METAINFO = dict(classes=('car', ), dataset='ApolloCar3D')


class CarModelLibrary:
    """The CAD models present under ``<root>/car_models`` (read once, on first use).

    Attributes:
        known_ids: the car ids whose ``.pkl`` exists.
    """

    def __init__(self, root: str, flip_xy: bool = True) -> None:
        self.root = root
        self.flip_xy = flip_xy
        self.known_ids = [k for k in range(len(CAR_MODEL_NAMES))
                          if osp.isfile(car_model_path(root, k))]
        if not self.known_ids:
            raise ApolloCar3DFormatError(
                f'{osp.join(root, "car_models")}: no ApolloCar3D car model (.pkl) found')
        self._cache: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}

    def __getitem__(self, car_id: int) -> Tuple[np.ndarray, np.ndarray]:
        """``(vertices (V, 3), faces (F, 3) 0-indexed)`` of a car id (object frame)."""
        if car_id not in self._cache:
            self._cache[car_id] = read_car_model(car_model_path(self.root, car_id),
                                                 self.flip_xy)
        return self._cache[car_id]


def mask_box(mask: np.ndarray) -> List[float]:
    """Tight ``[x1, y1, x2, y2]`` of a boolean mask (pixel ``i`` spans ``[i, i + 1)``)."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return [0.0, 0.0, 0.0, 0.0]
    return [float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1)]


def _rle(mask: np.ndarray) -> dict:
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return dict(size=[int(s) for s in rle['size']], counts=rle['counts'].decode('ascii'))


def annotate_image(cars: List[dict], library: CarModelLibrary, cam2img: np.ndarray,
                   image_size: Tuple[int, int], min_visible_px: int = 1) -> List[dict]:
    """The info instances of one image (module doc) from its parsed car poses."""
    posed, names = [], []
    for car in cars:
        verts, faces = library[car['car_id']]
        pose = torch.from_numpy(np.asarray(car['pose'], dtype=np.float64))
        posed.append((pose_vertices(torch.from_numpy(verts), pose[:3], pose[3:]).numpy(),
                      faces))
        names.append(car_model_path(library.root, car['car_id']))
    raster = rasterize_meshes(posed, cam2img, image_size, names=names)
    instances = []
    for k, car in enumerate(cars):
        visible = raster.mesh_index == k
        area = int(visible.sum())
        ignore = area < min_visible_px
        box = mask_box(mesh_silhouette(*posed[k], cam2img, image_size) if ignore else visible)
        instances.append(dict(
            bbox=box, bbox_label=0, mask=_rle(visible), ignore_flag=int(ignore),
            car_id=int(car['car_id']), rotation=[float(a) for a in car['pose'][:3]],
            translation=[float(a) for a in car['pose'][3:]], area=area,
            visible_rate=float(area / raster.coverage[k]) if raster.coverage[k] else 0.0))
    return instances


def convert_apollocar3d(root: str, out_dir: str, splits: Optional[Dict[str, str]] = None,
                        min_visible_px: int = 1, flip_xy: bool = True,
                        progress: bool = True) -> Dict[str, object]:
    """Convert ApolloCar3D's raw layout under ``root`` into ``<out_dir>`` infos (module doc).

    Args:
        root: the dataset root (``images/``, ``car_poses/``, ``car_models/``, ``split/``).
        out_dir: where ``apollocar3d_infos_<split>.pkl`` go (created).
        splits: ``{split name: split file}``, relative paths under ``root``;
            default :data:`DEFAULT_SPLITS`.
        min_visible_px: cars with fewer visible pixels get ``ignore_flag = 1``.
        flip_xy: the official ``.pkl`` x / y flip (see
            :mod:`~mono3d_plugins.datasets.apollocar3d_raw`).
        progress: show a progress bar per split.

    Returns:
        dict: ``paths`` {split: infos file}, ``images`` / ``instances`` / ``ignored``
        {split: count}, ``seconds`` (wall time of the conversion).
    """
    start = time.perf_counter()
    splits = dict(DEFAULT_SPLITS if splits is None else splits)
    camera = read_camera(root)
    cam2img = camera_matrix(camera)
    size = (camera['height'], camera['width'])
    library = CarModelLibrary(root, flip_xy)
    os.makedirs(out_dir, exist_ok=True)
    result = dict(paths={}, images={}, instances={}, ignored={})
    for split, split_file in splits.items():
        names = read_split(osp.join(root, split_file))
        data_list = []
        for idx, name in enumerate(tqdm(names, desc=f'apollocar3d {split}', unit='image',
                                        disable=not progress)):
            image = osp.join(root, 'images', name + '.jpg')
            if not osp.isfile(image):
                raise ApolloCar3DFormatError(f'{osp.join(root, split_file)}: image {image} '
                                             'does not exist')
            cars = read_car_poses(osp.join(root, 'car_poses', name + '.json'),
                                  library.known_ids)
            data_list.append(dict(
                img_path=name + '.jpg', img_id=idx, sample_idx=idx, height=size[0],
                width=size[1], cam2img=cam2img.tolist(),
                instances=annotate_image(cars, library, cam2img, size, min_visible_px)))
        path = osp.join(out_dir, f'apollocar3d_infos_{split}.pkl')
        dump(dict(metainfo=dict(METAINFO, camera=camera, split=split), data_list=data_list),
             path)
        result['paths'][split] = path
        result['images'][split] = len(data_list)
        result['instances'][split] = sum(len(d['instances']) for d in data_list)
        result['ignored'][split] = sum(i['ignore_flag'] for d in data_list
                                       for i in d['instances'])
    result['seconds'] = time.perf_counter() - start
    return result
