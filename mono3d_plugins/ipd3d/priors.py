"""SMOKE's regression priors computed from training infos (not guessed).

``SMOKECoder`` decodes ``z = base_depth[0] + base_depth[1] * delta_z`` and
``dims = base_dims[label] * exp(delta_dims)`` with ``dims`` in the order of
mmdet3d camera boxes, (l, h, w) (upstream's KITTI config has Pedestrian
``(0.88, 1.73, 0.67)``). :func:`compute_smoke_priors` reads mmdet3d v2 info files
and returns

- ``base_dims[c]``: the mean (l, h, w) of the camera boxes of class ``c``
  (``bbox_3d[3:6]`` of every ``cam_instances`` entry);
- ``base_depth``: (mean, standard deviation) of the depth ``z = bbox_3d[2]`` of
  every box of the selected classes (population std; z is the same for the
  bottom centre of KITTI boxes and the gravity centre of nuScenes boxes).

Every camera of ``cam_instances`` is used unless ``cam_key`` names some; an
object seen by two cameras counts once per camera, as monocular training sees
it. :func:`smoke_coder_config` prints the result as a config snippet; the
console tool is :mod:`mono3d_plugins.cli.ipd3d_priors`, whose ``--json`` file
:func:`smoke_coder_from_file` turns into a config's ``bbox_coder`` (the IPD3D
nuScenes configs read their priors that way and refuse to parse without them).
"""
import json
import os
from typing import Dict, List, Optional, Sequence, Union

import mmengine
import numpy as np

PathLike = Union[str, os.PathLike]


def _id_to_name(info: dict, path: PathLike) -> Dict[int, str]:
    categories = info.get('metainfo', {}).get('categories') if isinstance(info, dict) else None
    if not isinstance(categories, dict) or 'data_list' not in info:
        raise ValueError(f'{path}: not an mmdet3d v2 info file (needs metainfo.categories and '
                         'data_list)')
    return {label: name for name, label in categories.items() if label >= 0}


def _camera_boxes(info_files: Sequence[PathLike], classes: Optional[Sequence[str]],
                  cam_key: Optional[Union[str, Sequence[str]]]):
    """Collect (class name, bbox_3d) of the selected classes and cameras."""
    cams = [cam_key] if isinstance(cam_key, str) else cam_key
    seen_cams = set()
    boxes = []
    for path in info_files:
        info = mmengine.load(path)
        id_to_name = _id_to_name(info, path)
        if classes is None:
            classes = [id_to_name[label] for label in sorted(id_to_name)]
        for i, sample in enumerate(info['data_list']):
            cam_instances = sample.get('cam_instances')
            if cam_instances is None:
                raise ValueError(f"{path}: data_list[{i}] has no 'cam_instances' (camera-frame "
                                 'boxes); convert the dataset with mmdet3d 1.x '
                                 '(tools/create_data.py) to write them')
            for cam in (cams or cam_instances):
                if cam not in cam_instances:
                    continue
                seen_cams.add(cam)
                for j, inst in enumerate(cam_instances[cam]):
                    name = id_to_name.get(inst.get('bbox_label_3d', inst.get('bbox_label', -1)))
                    if name not in classes:
                        continue
                    bbox = np.asarray(inst.get('bbox_3d', []), dtype=np.float64)
                    if bbox.shape[0] < 7 or not np.isfinite(bbox[:7]).all():
                        raise ValueError(f"{path}: data_list[{i}] cam_instances['{cam}'][{j}] "
                                         f"has an unusable 'bbox_3d': {bbox.tolist()}")
                    boxes.append((name, bbox[:7]))
    missing_cams = sorted(set(cams or ()) - seen_cams)
    if missing_cams:
        raise ValueError(f'cameras {missing_cams} are in no sample of {list(info_files)}')
    return list(classes), boxes


def compute_smoke_priors(info_files: Union[PathLike, Sequence[PathLike]],
                         classes: Optional[Sequence[str]] = None,
                         cam_key: Optional[Union[str, Sequence[str]]] = None) -> dict:
    """Per-class mean (l, h, w) and the depth (mean, std) of the training boxes.

    Args:
        info_files: one or several mmdet3d v2 info files (.pkl / .json).
        classes: class names in label order of the head; default: the
            categories (label >= 0) of the first info file.
        cam_key: a camera name or names of ``cam_instances`` (e.g. ``'CAM2'``,
            ``'CAM_FRONT'``); default: every camera.

    Returns:
        dict (JSON-ready): ``classes``; ``base_dims`` [[l, h, w], ...] in the order
        of ``classes``; ``base_depth`` [mean, std]; ``num_instances`` per class.

    Raises:
        ValueError: an unreadable info layout or sample, a requested camera that
            no sample has, or a class without any box (a prior must not be
            guessed).
    """
    if isinstance(info_files, (str, os.PathLike)):
        info_files = [info_files]
    classes, boxes = _camera_boxes(info_files, classes, cam_key)
    counts = {name: 0 for name in classes}
    for name, _ in boxes:
        counts[name] += 1
    empty = [name for name, n in counts.items() if n == 0]
    if empty:
        raise ValueError(f'no camera boxes of classes {empty} in {list(info_files)}'
                         + (f' (cameras {cam_key})' if cam_key is not None else ''))
    names = np.array([name for name, _ in boxes])
    bboxes = np.stack([bbox for _, bbox in boxes])
    base_dims = [bboxes[names == name, 3:6].mean(axis=0).tolist() for name in classes]
    depth = bboxes[:, 2]
    return dict(classes=classes, base_dims=base_dims,
                base_depth=[float(depth.mean()), float(depth.std())],
                num_instances=[counts[name] for name in classes])


def smoke_coder_config(priors: dict, decimals: int = 2, code_size: int = 7) -> str:
    """The priors as a ``bbox_coder = dict(type='SMOKECoder', ...)`` config statement.

    Args:
        priors (dict): output of :func:`compute_smoke_priors`.
        decimals (int): rounding of the printed values.
        code_size (int): ``SMOKECoder.code_size`` (7: x, y, z, l, h, w, yaw).

    Returns:
        str: Python source, one class per line with its name and number of boxes.
    """
    def fmt(values: List[float]) -> str:
        return '(' + ', '.join(f'{round(v, decimals)}' for v in values) + ')'

    total = sum(priors['num_instances'])
    lines = ['bbox_coder = dict(',
             "    type='SMOKECoder',",
             f"    base_depth={fmt(priors['base_depth'])},  # z mean, std; boxes: {total}",
             '    base_dims=(  # mean (l, h, w)']
    for name, dims, n in zip(priors['classes'], priors['base_dims'], priors['num_instances']):
        lines.append(f'        {fmt(dims)},  # {name}; boxes: {n}')
    lines += ['    ),', f'    code_size={code_size})']
    return '\n'.join(lines) + '\n'


def smoke_coder_from_file(path: PathLike, classes: Sequence[str], code_size: int = 7) -> dict:
    """``dict(type='SMOKECoder', ...)`` with the priors of a ``mono3d-ipd3d-priors --json`` file.

    For configs (``bbox_coder=smoke_coder_from_file(path, class_names)``): a
    config that trains on real data gets its priors from that data's training
    infos, and cannot be parsed with missing or mismatched ones.

    Args:
        path: the JSON written by :func:`compute_smoke_priors` (the CLI's ``--json``).
        classes: the head's class names in label order; the file must list the
            same classes in the same order (``base_dims[label]`` is looked up by label).
        code_size (int): ``SMOKECoder.code_size``.

    Returns:
        dict: ``type``, ``base_depth`` (mean, std), ``base_dims`` ((l, h, w) per
        class, in the order of ``classes``) and ``code_size``.

    Raises:
        FileNotFoundError: no file at ``path``; the message gives the command
            that writes it.
        ValueError: other classes or another order, or unusable values (not
            finite, non-positive sizes, depth std <= 0).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(
            f'SMOKE priors file {path!r} does not exist. Compute the priors from the training '
            'infos first:\n    mono3d-ipd3d-priors <infos_train.pkl> --classes '
            + ' '.join(classes) + f' --json {path}')
    with open(path, encoding='utf-8') as f:
        priors = json.load(f)
    if list(priors.get('classes', ())) != list(classes):
        raise ValueError(f'{path}: priors for classes {priors.get("classes")}, but the head '
                         f'predicts {list(classes)} (labels in this order)')
    base_depth = np.asarray(priors.get('base_depth', ()), dtype=np.float64)
    base_dims = np.asarray(priors.get('base_dims', ()), dtype=np.float64)
    if base_depth.shape != (2, ) or not np.isfinite(base_depth).all() or base_depth[1] <= 0:
        raise ValueError(f'{path}: base_depth must be a finite (mean, std > 0), got '
                         f'{priors.get("base_depth")}')
    if (base_dims.shape != (len(classes), 3) or not np.isfinite(base_dims).all()
            or (base_dims <= 0).any()):
        raise ValueError(f'{path}: base_dims must be {len(classes)} positive finite (l, h, w), '
                         f'got {priors.get("base_dims")}')
    return dict(type='SMOKECoder', base_depth=tuple(base_depth.tolist()),
                base_dims=tuple(tuple(dims) for dims in base_dims.tolist()),
                code_size=code_size)
