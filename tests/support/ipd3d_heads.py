"""Hand-built IPD3DHead / SMOKE head inputs: tiny feature maps (B x 64 x 24 x 80, stride 4
of a 96 x 320 image) and Det3DDataSample ground truth with camera boxes, their projected
centres and 2D boxes."""
import numpy as np
import torch
from mmdet3d.registry import MODELS
from mmdet3d.structures import CameraInstance3DBoxes, Det3DDataSample
from mmengine.structures import InstanceData

FEAT_H, FEAT_W, STRIDE = 24, 80, 4
IMG_H, IMG_W = FEAT_H * STRIDE, FEAT_W * STRIDE
K3 = [[190.0, 0.0, 160.0], [0.0, 190.0, 48.0], [0.0, 0.0, 1.0]]
K4 = [row + [0.0] for row in K3] + [[0.0, 0.0, 0.0, 1.0]]
NUS_CLASSES = ('car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
               'motorcycle', 'pedestrian', 'traffic_cone', 'barrier')
NUS_DIMS = ((4.6, 1.7, 1.9), (6.9, 2.8, 2.5), (12.3, 3.9, 2.9), (11.0, 3.5, 2.9),
            (6.4, 3.2, 2.8), (1.7, 1.3, 0.6), (2.1, 1.5, 0.8), (0.7, 1.8, 0.7),
            (0.4, 1.1, 0.4), (0.5, 1.0, 2.5))
NUS_CODER = dict(type='SMOKECoder', base_depth=(28.01, 16.32), base_dims=NUS_DIMS, code_size=7)
KITTI_DIMS = ((0.88, 1.73, 0.67), (1.78, 1.70, 0.58), (3.88, 1.63, 1.53))


def _project(points, cam2img):
    k = torch.tensor(cam2img, dtype=torch.float32)[:3, :3]
    uvw = points @ k.T
    return uvw[..., :2] / uvw[..., 2:3]


def make_sample(boxes, labels, cam2img=K4, affine_aug=False):
    """A Det3DDataSample with bottom-centre camera boxes (n, 7 | 9), their centres, 2D boxes."""
    boxes = torch.as_tensor(boxes, dtype=torch.float32)
    boxes = boxes.view(0, 7) if boxes.numel() == 0 else boxes
    boxes3d = CameraInstance3DBoxes(boxes, box_dim=boxes.shape[1])
    labels = torch.as_tensor(labels, dtype=torch.long).view(-1)
    centers = _project(boxes3d.gravity_center, cam2img)
    corners = _project(boxes3d.corners, cam2img)
    bboxes = torch.cat([corners.min(1).values, corners.max(1).values], dim=1)
    bboxes[:, 0::2] = bboxes[:, 0::2].clamp(0, IMG_W - 1)
    bboxes[:, 1::2] = bboxes[:, 1::2].clamp(0, IMG_H - 1)
    sample = Det3DDataSample(metainfo=dict(
        cam2img=cam2img, trans_mat=np.diag([1 / STRIDE, 1 / STRIDE, 1]).astype(np.float32),
        pad_shape=(IMG_H, IMG_W), img_shape=(IMG_H, IMG_W), affine_aug=affine_aug,
        box_type_3d=CameraInstance3DBoxes))
    sample.gt_instances_3d = InstanceData(bboxes_3d=boxes3d, labels_3d=labels,
                                          centers_2d=centers, depths=boxes3d.tensor[:, 2])
    sample.gt_instances = InstanceData(bboxes=bboxes, labels=labels.clone())
    return sample


def random_boxes(labels, dims, seed):
    """Boxes in front of the camera whose centres project inside the image."""
    gen = torch.Generator().manual_seed(seed)
    n = len(labels)
    z = 8 + 22 * torch.rand(n, generator=gen)
    x = (torch.rand(n, generator=gen) - 0.5) * 1.2 * z * 0.5
    dim = torch.tensor([dims[label] for label in labels]).view(n, 3)
    y = 1.6 + 0.2 * torch.rand(n, generator=gen)
    yaw = (torch.rand(n, generator=gen) - 0.5) * 2 * np.pi
    return torch.cat([torch.stack([x, y, z], 1), dim, yaw[:, None]], 1)


def kitti_batch(seed=0, affine_aug=(False, False, False)):
    """Three images: 3 objects, none, 2 objects (labels of KITTI's 3 classes)."""
    labels = ([2, 0, 1], [], [2, 2])
    return [make_sample(random_boxes(lab, KITTI_DIMS, seed + i), lab, affine_aug=aug)
            for i, (lab, aug) in enumerate(zip(labels, affine_aug))]


def features(batch_size, seed=0):
    return torch.randn(batch_size, 64, FEAT_H, FEAT_W,
                       generator=torch.Generator().manual_seed(seed))


def perturb(head, seed=0, cls_bias=4.0):
    """Random weights (init std 0.01 gives near-constant maps) and a heatmap with peaks."""
    gen = torch.Generator().manual_seed(seed)
    head.init_weights()
    with torch.no_grad():
        for p in head.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.05)
        head.conv_cls.bias.add_(cls_bias)
    return head


def build_pair(smoke_cfg, **ipd_kwargs):
    smoke = perturb(MODELS.build(smoke_cfg))
    ipd = MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None, use_orc=False,
                            **ipd_kwargs))
    ipd.load_state_dict(smoke.state_dict())  # strict: same module tree as upstream
    return smoke, ipd


def metas(samples):
    return [s.metainfo for s in samples]


def gts(samples):
    return ([s.gt_instances_3d for s in samples], [s.gt_instances for s in samples])


def train_on_fixed_batch(head, loss_name, steps=60, lr=1e-3):
    """Train ``head`` (initialised, seed 0) with Adam on the first sample of
    :func:`kitti_batch` and fixed features, on the sum of all its losses; returns the
    history of ``loss_name``."""
    torch.manual_seed(0)
    head.init_weights()
    samples = kitti_batch()[:1]
    x = (features(1), )
    optim = torch.optim.Adam(head.parameters(), lr=lr)
    history = []
    for _ in range(steps):
        losses = head.loss(x, samples)
        optim.zero_grad()
        sum(losses.values()).backward()
        optim.step()
        history.append(losses[loss_name].item())
    return history


def check_optional_loss(plain_head, head, loss_name):
    """``loss_name`` is absent from ``plain_head``'s losses and, in ``head``, an exact zero that
    stays in the graph on a batch without objects."""
    assert loss_name not in plain_head.loss((features(3), ), kitti_batch())
    empty = [make_sample(torch.zeros(0, 7), []) for _ in range(2)]
    loss = head.loss((features(2), ), empty)[loss_name]
    assert loss.item() == 0 and loss.grad_fn is not None
