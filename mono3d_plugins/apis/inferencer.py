"""``Mono3DInferencer``: a monocular 3D detector on images whose cameras travel with them.

Upstream's mono demo (``MonoDet3DInferencer``, ``mono_det_demo.py``) reads the intrinsics
from a dataset info ``.pkl``. Here every image comes with its own ``cam2img`` (from
``--intrinsics fx,fy,cx,cy``, a KITTI calib file or a nuScenes ``calibrated_sensor``
record, see :mod:`.camera`) and, for configs whose pipeline loads an external depth map
(GAC3D's ``LoadDepthMap``), its depth PNG. The config's own test pipeline runs on a
KITTI-style data info built for the image (``images['CAM2']`` with ``img_path``,
``cam2img``, ``depth_map``), so any mono config whose pipeline starts with
``LoadImageFromFileMono3D`` works: IPD3D, GAC3D, upstream SMOKE.

Image size: the network input keeps the config's input width and the image's aspect ratio
(height rounded to a multiple of 32), i.e. ``AffineResize(img_scale=(W_cfg, H))`` where
``H = 32 round(W_cfg h / (32 w))``; for the config's own camera this is the config's
input. Predictions come back in the image's own camera.

Inputs are checked before any output is written; bad input raises
:class:`~.camera.Mono3DInputError` with a one-line message.
"""
import copy
import json
import os
import os.path as osp
from typing import Dict, List, Optional, Sequence, Union

import cv2
import numpy as np

from .camera import CameraCalib, Mono3DInputError, check_projection
from .visualization import GT_COLOR, bev_figure, draw_boxes, label_color

#: Score threshold of the boxes returned and drawn when none is given.
DEFAULT_SCORE_THR = 0.3
#: The network input height is a multiple of this (the backbones' total stride).
INPUT_STRIDE = 32


def read_image(path: str) -> np.ndarray:
    """BGR uint8 image at ``path``; :class:`Mono3DInputError` if missing or not an image."""
    path = str(path)
    if not osp.isfile(path):
        raise Mono3DInputError(f'image {path}: no such file')
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise Mono3DInputError(f'image {path}: not an image OpenCV can read')
    return image


def input_size(config_width: int, image_width: int, image_height: int) -> tuple:
    """``(W, H)`` of the network input for an image (module docstring)."""
    height = config_width * image_height / image_width
    return config_width, max(INPUT_STRIDE, INPUT_STRIDE * int(round(height / INPUT_STRIDE)))


def _is_matrix(value) -> bool:
    """Whether ``value`` is one 2-D matrix (not a list of cameras)."""
    try:
        return np.asarray(value, dtype=np.float64).ndim == 2
    except (TypeError, ValueError):
        return False


def _test_pipeline(cfg) -> List[dict]:
    """The config's test pipeline (test dataloader's dataset, a concat's first, or
    ``test_pipeline``)."""
    dataset = (cfg.get('test_dataloader') or {}).get('dataset') or {}
    if 'datasets' in dataset:
        dataset = dataset['datasets'][0]
    pipeline = dataset.get('pipeline') or cfg.get('test_pipeline')
    return [copy.deepcopy(dict(t)) for t in pipeline] if pipeline else []


def _class_names(cfg, checkpoint_meta: Optional[dict]) -> List[str]:
    meta = (checkpoint_meta or {}).get('dataset_meta') or {}
    if meta.get('classes'):
        return list(meta['classes'])
    dataset = (cfg.get('test_dataloader') or {}).get('dataset') or {}
    if 'datasets' in dataset:
        dataset = dataset['datasets'][0]
    classes = (dataset.get('metainfo') or {}).get('classes') or cfg.get('class_names')
    return list(classes) if classes else []


def boxes_to_json(boxes: np.ndarray, scores: np.ndarray, labels: np.ndarray,
                  class_names: Sequence[str]) -> List[dict]:
    """One dict per box: camera-frame bottom centre ``x, y, z`` (m), ``l, h, w`` (m),
    ``yaw`` (KITTI ``rotation_y``, rad), ``score``, ``label`` (name) and ``label_id``."""
    out = []
    for box, score, label in zip(boxes, scores, labels):
        name = class_names[int(label)] if 0 <= int(label) < len(class_names) else str(label)
        out.append(dict(zip(('x', 'y', 'z', 'l', 'h', 'w', 'yaw'),
                            (round(float(v), 4) for v in box[:7])),
                        score=round(float(score), 4), label=name, label_id=int(label)))
    return out


class Mono3DInferencer:
    """Run a monocular 3D detector config (+ checkpoint) on images with their cameras.

    Follows mmdet3d's inferencers where they fit: built from a config path and a
    checkpoint, called on one input or a list, returns ``dict(predictions=...,
    visualization=...)`` and writes pictures and JSON with ``out_dir``.

    Args:
        config (str | Config): a config whose model is a monocular 3D detector
            (``SingleStageMono3DDetector``: IPD3D, GAC3D, SMOKE, ...).
        checkpoint (str, optional): weights; their keys and shapes must be the model's.
            None keeps the random initialisation (useful for smoke tests only).
        device (str): torch device.
        score_thr (float): boxes with a lower score are dropped from the results.

    Raises:
        Mono3DInputError: missing config / checkpoint, a config without a monocular
            model or test pipeline, a checkpoint of another model.
    """

    def __init__(self, config, checkpoint: Optional[str] = None, device: str = 'cpu',
                 score_thr: float = DEFAULT_SCORE_THR) -> None:
        from mmdet3d.models.detectors import SingleStageMono3DDetector
        from mmdet3d.registry import MODELS
        from mmdet3d.utils import register_all_modules
        from mmengine.config import Config

        import mono3d_plugins  # noqa: F401  (registers the plugins)

        register_all_modules(init_default_scope=True)
        if isinstance(config, Config):
            cfg = copy.deepcopy(config)
            name = getattr(config, 'filename', None) or 'config'
        else:
            name = str(config)
            if not osp.isfile(name):
                raise Mono3DInputError(f'config {name}: no such file')
            try:
                cfg = Config.fromfile(name)
            except Exception as exc:  # mmengine raises many types for a broken config
                raise Mono3DInputError(f'config {name}: cannot be parsed '
                                       f'({type(exc).__name__}: {exc})'.replace('\n', ' ')
                                       ) from None
        model_cfg = cfg.get('model')
        if not isinstance(model_cfg, dict) or 'type' not in model_cfg:
            raise Mono3DInputError(f'config {name}: has no model')
        model_cls = MODELS.get(model_cfg['type'])
        if model_cls is None or not issubclass(model_cls, SingleStageMono3DDetector):
            raise Mono3DInputError(f'config {name}: model {model_cfg["type"]!r} is not a '
                                   'monocular 3D detector (SingleStageMono3DDetector)')
        self.pipeline_cfg = _test_pipeline(cfg)
        types = [t.get('type') for t in self.pipeline_cfg]
        if 'LoadImageFromFileMono3D' not in types:
            raise Mono3DInputError(f'config {name}: its test pipeline does not start with '
                                   'LoadImageFromFileMono3D (not a monocular config)')
        resizes = [t for t in self.pipeline_cfg if 'img_scale' in t]
        if not resizes:
            raise Mono3DInputError(f'config {name}: its test pipeline has no resize with '
                                   'img_scale (AffineResize)')
        self.config_width = int(resizes[0]['img_scale'][0])
        self.needs_depth = 'LoadDepthMap' in types
        self.config_name = name
        self.cfg = cfg
        self.device = device
        self.score_thr = float(score_thr)
        model = MODELS.build(cfg.model)
        checkpoint_meta = None
        if checkpoint is not None:
            checkpoint_meta = self._load_weights(model, str(checkpoint))
        self.model = model.to(device).eval()
        self.class_names = _class_names(cfg, checkpoint_meta)
        self._pipelines: Dict[tuple, object] = {}

    def _load_weights(self, model, path: str) -> Optional[dict]:
        """Load ``path`` into ``model`` after checking every key and shape; its ``meta``."""
        from mmengine.runner import CheckpointLoader

        if not osp.isfile(path):
            raise Mono3DInputError(f'checkpoint {path}: no such file')
        try:
            checkpoint = CheckpointLoader.load_checkpoint(path, map_location='cpu')
        except Exception as exc:  # torch / pickle raise many types for a non-checkpoint
            raise Mono3DInputError(f'checkpoint {path}: cannot be read '
                                   f'({type(exc).__name__})') from None
        state = checkpoint.get('state_dict', checkpoint) if isinstance(checkpoint, dict) else None
        if not isinstance(state, dict):
            raise Mono3DInputError(f'checkpoint {path}: holds no state_dict')
        state = {k[len('module.'):] if k.startswith('module.') else k: v
                 for k, v in state.items()}
        own = model.state_dict()
        missing = [k for k in own if k not in state]
        unexpected = [k for k in state if k not in own]
        wrong = [k for k in own if k in state and tuple(getattr(state[k], 'shape', ())) !=
                 tuple(own[k].shape)]
        if missing or unexpected or wrong:
            example = (missing or unexpected or wrong)[0]
            raise Mono3DInputError(
                f'checkpoint {path} does not fit the model of {self.config_name}: '
                f'{len(missing)} missing, {len(unexpected)} unexpected and {len(wrong)} '
                f'mis-shaped weights (e.g. {example}); is it a checkpoint of another model?')
        model.load_state_dict(state, strict=True)
        return checkpoint.get('meta') if isinstance(checkpoint, dict) else None

    def _pipeline(self, size: tuple):
        from mmengine.dataset import Compose

        if size not in self._pipelines:
            steps = copy.deepcopy(self.pipeline_cfg)
            for step in steps:
                if 'img_scale' in step:
                    step['img_scale'] = size
            self._pipelines[size] = Compose(steps)
        return self._pipelines[size]

    # ------------------------------------------------------------------ checks
    def _check_inputs(self, images, cameras, depths) -> tuple:
        images = [images] if isinstance(images, (str, os.PathLike)) else list(images)
        if not images:
            raise Mono3DInputError('no image given')
        single = isinstance(cameras, CameraCalib) or _is_matrix(cameras)
        cameras = [cameras] * len(images) if single else list(cameras)
        if len(cameras) != len(images):
            raise Mono3DInputError(f'{len(images)} images but {len(cameras)} cameras')
        calibs = [c if isinstance(c, CameraCalib) else
                  CameraCalib(check_projection(c, f'camera of image {img}'))
                  for c, img in zip(cameras, images)]
        if self.needs_depth:
            if depths is None:
                raise Mono3DInputError(f'config {self.config_name} reads an external depth '
                                       'map for every image (LoadDepthMap): pass --depth')
            depths = [depths] if isinstance(depths, (str, os.PathLike)) else list(depths)
            if len(depths) != len(images):
                raise Mono3DInputError(f'{len(images)} images but {len(depths)} depth maps')
        else:
            depths = [None] * len(images)
        loaded = [read_image(p) for p in images]
        for path, image, depth in zip(images, loaded, depths):
            if depth is None:
                continue
            if not osp.isfile(str(depth)):
                raise Mono3DInputError(f'depth map {depth}: no such file')
            raw = cv2.imread(str(depth), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.ndim != 2:
                raise Mono3DInputError(f'depth map {depth}: not a one-channel image')
            if raw.shape != image.shape[:2]:
                raise Mono3DInputError(f'depth map {depth} is {raw.shape[1]}x{raw.shape[0]} but '
                                       f'image {path} is {image.shape[1]}x{image.shape[0]}')
        return [str(p) for p in images], loaded, calibs, depths

    # --------------------------------------------------------------- inference
    def predict(self, image: str, calib: CameraCalib, depth: Optional[str] = None,
                shape: Optional[tuple] = None):
        """The model's ``Det3DDataSample`` for one checked image (original camera)."""
        import torch
        from mmdet3d.structures import Box3DMode, CameraInstance3DBoxes
        from mmengine.dataset import pseudo_collate

        if shape is None:
            shape = read_image(image).shape
        cam = dict(img_path=osp.abspath(image), cam2img=calib.cam2img.tolist(),
                   height=int(shape[0]), width=int(shape[1]))
        if depth is not None:
            cam['depth_map'] = osp.abspath(str(depth))
        info = dict(images=dict(CAM2=cam), sample_idx=0, box_type_3d=CameraInstance3DBoxes,
                    box_mode_3d=Box3DMode.CAM, img_path=cam['img_path'])
        if calib.lidar2cam is not None:
            cam['lidar2cam'] = calib.lidar2cam.tolist()
            info['lidar2cam'] = calib.lidar2cam.tolist()
        data = self._pipeline(input_size(self.config_width, shape[1], shape[0]))(info)
        with torch.no_grad():
            batch = self.model.data_preprocessor(pseudo_collate([data]), training=False)
            for key, value in batch['inputs'].items():
                if isinstance(value, torch.Tensor):
                    batch['inputs'][key] = value.to(self.device)
            return self.model.predict(batch['inputs'], batch['data_samples'])[0]

    def __call__(self, inputs: Union[str, Sequence[str]], cameras, depths=None,
                 out_dir: Optional[str] = None, score_thr: Optional[float] = None,
                 gt_boxes: Optional[Sequence[np.ndarray]] = None,
                 titles: Optional[Sequence[str]] = None) -> dict:
        """Detect 3D boxes in ``inputs`` (image paths) seen by ``cameras``.

        Args:
            inputs: one image path or a list.
            cameras: one camera for all images or one per image: a :class:`CameraCalib`
                or a 3x3 / 3x4 / 4x4 ``cam2img``.
            depths: depth PNG path(s) (uint16, metres x 256) for configs with
                ``LoadDepthMap``; ignored otherwise.
            out_dir: when given, writes ``<stem>_boxes.png`` (projected boxes, class
                colour, score), ``<stem>_bev.png`` (bird's-eye view) and ``<stem>.json``
                per image, after every input has been checked and run.
            score_thr: drop boxes scored lower (default: the inferencer's).
            gt_boxes: optional (N, 7) camera boxes per image drawn in green
                (ground truth, for evaluation pictures).
            titles: optional BEV titles per image.

        Returns:
            dict: ``predictions``: per image ``dict(image, cam2img, boxes=[...])`` (see
            :func:`boxes_to_json`); ``visualization``: per image the written paths
            (empty without ``out_dir``).
        """
        thr = self.score_thr if score_thr is None else float(score_thr)
        images, loaded, calibs, depths = self._check_inputs(inputs, cameras, depths)
        predictions = []
        for path, image, calib, depth in zip(images, loaded, calibs, depths):
            sample = self.predict(path, calib, depth, image.shape)
            inst = sample.pred_instances_3d
            scores = inst.scores_3d.cpu().numpy()
            keep = scores >= thr
            boxes = inst.bboxes_3d.tensor.cpu().numpy()[keep, :7]
            labels = inst.labels_3d.cpu().numpy()[keep]
            predictions.append(dict(image=path, cam2img=calib.cam2img.tolist(),
                                    boxes=boxes_to_json(boxes, scores[keep], labels,
                                                        self.class_names)))
        visualization = []
        if out_dir is not None:
            os.makedirs(out_dir, exist_ok=True)
            for k, (pred, image, calib) in enumerate(zip(predictions, loaded, calibs)):
                gt = None if gt_boxes is None else gt_boxes[k]
                title = None if titles is None else titles[k]
                visualization.append(self.visualize(pred, image, calib, out_dir, gt, title))
        return dict(predictions=predictions, visualization=visualization)

    def visualize(self, prediction: dict, image: np.ndarray, calib: CameraCalib, out_dir: str,
                  gt_boxes: Optional[np.ndarray] = None, title: Optional[str] = None) -> dict:
        """Write the pictures and JSON of one prediction; returns their paths."""
        stem = osp.splitext(osp.basename(prediction['image']))[0]
        boxes = np.array([[b[k] for k in ('x', 'y', 'z', 'l', 'h', 'w', 'yaw')]
                          for b in prediction['boxes']]).reshape(-1, 7)
        colors = [label_color(b['label_id']) for b in prediction['boxes']]
        texts = [f'{b["label"]} {b["score"]:.2f}' for b in prediction['boxes']]
        canvas = image
        if gt_boxes is not None and len(gt_boxes):
            canvas = draw_boxes(canvas, gt_boxes, calib.cam2img, [GT_COLOR] * len(gt_boxes),
                                thickness=1)
        canvas = draw_boxes(canvas, boxes, calib.cam2img, colors, texts)
        paths = dict(image=osp.join(out_dir, f'{stem}_boxes.png'),
                     bev=osp.join(out_dir, f'{stem}_bev.png'),
                     json=osp.join(out_dir, f'{stem}.json'))
        cv2.imwrite(paths['image'], canvas)
        fig = bev_figure(boxes, colors, gt_boxes, calib.cam2img, image.shape[1],
                         title or osp.basename(prediction['image']))
        fig.savefig(paths['bev'], dpi=90)
        import matplotlib.pyplot as plt
        plt.close(fig)
        with open(paths['json'], 'w') as f:
            json.dump(dict(prediction, box_origin='bottom centre, camera frame (x right, '
                                                  'y down, z forward), metres'), f, indent=1)
        return paths
