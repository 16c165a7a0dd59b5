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
rotation=[roll, pitch, yaw], translation=[x, y, z], area, visible_rate) and, when the root
has a ``keypoints/`` folder, ``keypoints`` (66, 3) ``[x, y, visibility]`` (pixels of the
full image; visibility 1 for the labelled keypoints, ``[0, 0, 0]`` for the others and for
every keypoint of a car without a file), read from ApolloCar3D's keypoint files
(:mod:`~mono3d_plugins.datasets.apollocar3d_raw`); without the folder no instance has the
key. A file goes to a car by ``keypoint_assignment``: ``'index'`` (default) the file's
instance index = the car's index in ``car_poses/<name>.json`` (the layout the synthetic
world writes; an index without a car raises), or ``'mask'`` for files without that
mapping (the real ones, see the raw module): files and cars are matched one to one
(Hungarian, :func:`scipy.optimize.linear_sum_assignment`) maximising the number of the
file's keypoints inside the car's rendered visible mask; a file with no keypoint on any
matched car is left out and counted (``unmatched_keypoint_files``). An image without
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
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from ..checks import check_choice
from ..datasets.apollocar3d_raw import (
    CAR_MODEL_NAMES,
    NUM_KEYPOINTS,
    ApolloCar3DFormatError,
    camera_matrix,
    car_model_path,
    keypoint_files,
    read_camera,
    read_car_model,
    read_car_poses,
    read_keypoints,
    read_split,
)
from ..geometry.mesh_raster import mesh_silhouette, rasterize_meshes
from ..geometry.rotations import pose_vertices

__all__ = ['CarModelLibrary', 'DEFAULT_SPLITS', 'KEYPOINT_ASSIGNMENTS', 'annotate_image',
           'assign_keypoints', 'convert_apollocar3d', 'mask_box']

#: split name -> split file (relative to the root)
DEFAULT_SPLITS = {'train': 'split/train.txt', 'val': 'split/val.txt'}
METAINFO = dict(classes=('car', ), dataset='ApolloCar3D')
#: how keypoint files go to the cars of an image (module doc)
KEYPOINT_ASSIGNMENTS = ('index', 'mask')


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


def assign_keypoints(files: Dict[int, Tuple[str, np.ndarray]], num_cars: int,
                     mesh_index: np.ndarray, assignment: str, pose_file: str
                     ) -> Tuple[List[Optional[np.ndarray]], List[str]]:
    """Give each car of an image its keypoint file's ``(K, 3)`` array (module doc).

    Args:
        files: ``{instance index: (path, (K, 3) keypoints)}`` of the image.
        num_cars: cars in the image's pose file.
        mesh_index: ``(H, W)`` the car seen at each pixel (the converter's z-buffer).
        assignment: one of :data:`KEYPOINT_ASSIGNMENTS`.
        pose_file: the image's ``car_poses`` json (named in errors).

    Returns:
        tuple: per car its array or None, and the paths of the files left out ('mask').
    """
    per_car: List[Optional[np.ndarray]] = [None] * num_cars
    if assignment == 'index':
        for index, (path, keypoints) in sorted(files.items()):
            if index >= num_cars:
                raise ApolloCar3DFormatError(
                    f'{path}: keypoints of car {index}, but {pose_file} has {num_cars} cars '
                    f'(indices 0..{num_cars - 1})')
            per_car[index] = keypoints
        return per_car, []
    order = sorted(files)
    height, width = mesh_index.shape
    hits = np.zeros((len(order), num_cars))
    for row, index in enumerate(order):
        keypoints = files[index][1]
        x, y = keypoints[keypoints[:, 2] > 0, :2].T
        inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        seen = mesh_index[y[inside].astype(np.int64), x[inside].astype(np.int64)]
        hits[row] = np.bincount(seen[seen >= 0], minlength=num_cars)[:num_cars]
    matched = set()
    for row, car in zip(*linear_sum_assignment(-hits)):
        if hits[row, car] > 0:
            per_car[car] = files[order[row]][1]
            matched.add(row)
    return per_car, [files[order[r]][0] for r in range(len(order)) if r not in matched]


def annotate_image(cars: List[dict], library: CarModelLibrary, cam2img: np.ndarray,
                   image_size: Tuple[int, int], min_visible_px: int = 1,
                   keypoints: Optional[Dict[int, Tuple[str, np.ndarray]]] = None,
                   num_keypoints: int = NUM_KEYPOINTS, keypoint_assignment: str = 'index',
                   pose_file: str = 'car poses') -> Tuple[List[dict], List[str]]:
    """The info instances of one image (module doc) from its parsed car poses.

    ``keypoints``: the image's keypoint files (:func:`assign_keypoints`); None: the
    instances get no ``keypoints`` key. Returns the instances and the keypoint files left
    out.
    """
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
    if keypoints is None:
        return instances, []
    per_car, unmatched = assign_keypoints(keypoints, len(cars), raster.mesh_index,
                                          keypoint_assignment, pose_file)
    for inst, array in zip(instances, per_car):
        inst['keypoints'] = (np.zeros((num_keypoints, 3)) if array is None else array).tolist()
    return instances, unmatched


def convert_apollocar3d(root: str, out_dir: str, splits: Optional[Dict[str, str]] = None,
                        min_visible_px: int = 1, flip_xy: bool = True,
                        keypoints: Optional[bool] = None, num_keypoints: int = NUM_KEYPOINTS,
                        keypoint_assignment: str = 'index',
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
        keypoints: read the keypoint files; None (default): when ``<root>/keypoints``
            exists; True without that folder raises.
        num_keypoints: keypoints per car (ApolloCar3D: 66); ids at or above raise.
        keypoint_assignment: ``'index'`` or ``'mask'`` (module doc).
        progress: show a progress bar per split.

    Returns:
        dict: ``paths`` {split: infos file}, ``images`` / ``instances`` / ``ignored``
        {split: count}, ``keypoint_instances`` {split: cars with a visible keypoint} and
        ``unmatched_keypoint_files`` {split: paths} (empty unless keypoints are read),
        ``seconds`` (wall time of the conversion).
    """
    start = time.perf_counter()
    splits = dict(DEFAULT_SPLITS if splits is None else splits)
    camera = read_camera(root)
    cam2img = camera_matrix(camera)
    size = (camera['height'], camera['width'])
    library = CarModelLibrary(root, flip_xy)
    check_choice('keypoint_assignment', keypoint_assignment, KEYPOINT_ASSIGNMENTS)
    has_keypoints = osp.isdir(osp.join(root, 'keypoints'))
    if keypoints and not has_keypoints:
        raise ApolloCar3DFormatError(f'{osp.join(root, "keypoints")}: keypoints were asked '
                                     'for, but the folder does not exist')
    keypoints = has_keypoints if keypoints is None else keypoints
    os.makedirs(out_dir, exist_ok=True)
    result = dict(paths={}, images={}, instances={}, ignored={}, keypoint_instances={},
                  unmatched_keypoint_files={})
    for split, split_file in splits.items():
        names = read_split(osp.join(root, split_file))
        data_list, unmatched = [], []
        for idx, name in enumerate(tqdm(names, desc=f'apollocar3d {split}', unit='image',
                                        disable=not progress)):
            image = osp.join(root, 'images', name + '.jpg')
            if not osp.isfile(image):
                raise ApolloCar3DFormatError(f'{osp.join(root, split_file)}: image {image} '
                                             'does not exist')
            pose_file = osp.join(root, 'car_poses', name + '.json')
            cars = read_car_poses(pose_file, library.known_ids)
            files = None
            if keypoints:
                files = {k: (path, read_keypoints(path, num_keypoints))
                         for k, path in keypoint_files(root, name).items()}
            instances, left_out = annotate_image(
                cars, library, cam2img, size, min_visible_px, keypoints=files,
                num_keypoints=num_keypoints, keypoint_assignment=keypoint_assignment,
                pose_file=pose_file)
            unmatched += left_out
            data_list.append(dict(
                img_path=name + '.jpg', img_id=idx, sample_idx=idx, height=size[0],
                width=size[1], cam2img=cam2img.tolist(), instances=instances))
        path = osp.join(out_dir, f'apollocar3d_infos_{split}.pkl')
        dump(dict(metainfo=dict(METAINFO, camera=camera, split=split), data_list=data_list),
             path)
        result['paths'][split] = path
        result['images'][split] = len(data_list)
        result['instances'][split] = sum(len(d['instances']) for d in data_list)
        result['ignored'][split] = sum(i['ignore_flag'] for d in data_list
                                       for i in d['instances'])
        result['keypoint_instances'][split] = sum(
            bool(np.any(np.asarray(i['keypoints'])[:, 2])) for d in data_list
            for i in d['instances'] if 'keypoints' in i)
        result['unmatched_keypoint_files'][split] = unmatched
    result['seconds'] = time.perf_counter() - start
    return result
