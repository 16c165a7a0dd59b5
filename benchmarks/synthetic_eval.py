"""Evaluation shared by the synthetic-world benchmarks: image-space depth matching and the
nuScenes-style metrics of :class:`mono3d_plugins.evaluation.CameraGroupMetric` over
per-sample predictions (``dict(pred=Det3DDataSample, info=dataset data info)``)."""
import numpy as np


def project(points: np.ndarray, cam2img) -> np.ndarray:
    """Pixel coordinates (N, 2) of camera-frame points (N, 3)."""
    from mono3d_plugins.geometry import to_4x4
    P = to_4x4(cam2img)
    hom = points @ P[:3, :3].T + P[:3, 3]
    return hom[:, :2] / hom[:, 2:3]


def depth_matches(samples, score_thr: float) -> np.ndarray:
    """(z_gt, z_pred) of GT objects matched in the image to a prediction (module docstring)."""
    rows = []
    for s in samples:
        ann = s['info']['eval_ann_info']
        gt = ann['gt_bboxes_3d']
        if len(gt) == 0:
            continue
        inst = s['pred'].pred_instances_3d
        keep = inst.scores_3d.numpy() >= score_thr
        boxes = inst.bboxes_3d[keep]
        if len(boxes) == 0:
            continue
        cam2img = s['info']['images']['CAM2']['cam2img']
        gt_uv = project(gt.gravity_center.numpy(), cam2img)
        pred_uv = project(boxes.gravity_center.numpy(), cam2img)
        diag = np.linalg.norm(ann['gt_bboxes'][:, 2:] - ann['gt_bboxes'][:, :2], axis=1)
        dist = np.linalg.norm(gt_uv[:, None] - pred_uv[None], axis=2)
        for g in range(len(gt)):
            p = int(dist[g].argmin())
            if dist[g, p] < 0.5 * diag[g]:
                rows.append((float(gt.gravity_center[g, 2]), float(boxes.gravity_center[p, 2])))
    return np.asarray(rows).reshape(-1, 2)


def group_metrics(samples, classes) -> dict:
    from mono3d_plugins.evaluation import CameraGroupMetric
    metric = CameraGroupMetric(camera_groups={'cam': ['cam']}, with_all=False,
                               tp_error_mode='mean', camera_key_fn=lambda sample: 'cam')
    metric.dataset_meta = dict(classes=list(classes))
    for s in samples:
        pred = s['pred']
        metric.process({}, [dict(pred_instances_3d=pred.pred_instances_3d,
                                 eval_ann_info=s['info']['eval_ann_info'],
                                 img_path=pred.metainfo.get('img_path', ''))])
    return metric.compute_metrics(metric.results)


