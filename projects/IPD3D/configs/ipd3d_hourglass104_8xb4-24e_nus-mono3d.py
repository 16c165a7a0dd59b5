# IPD3D, the paper's nuScenes setting (IPD3D Sec. IV-B, Tables I-III): HourglassNet-104,
# IPD at the feature level with Phi = 1000, the IPD3D head (enlarged positives, the six
# CBGS class groups, ORC), 6-camera nuScenes monocular, 24 epochs of SGD on 8 GPUs x 4.
#
# Model. mmdet's HourglassNet with its defaults is Hourglass-104 (2 stacks, 5
# downsamplings, stride-4 outputs of 256 channels; inputs must be multiples of 128; no
# ImageNet weights exist, the paper is silent about initialisation: trained from scratch
# here, `load_from` a COCO CenterNet/CornerNet HG-104 checkpoint is an option). It returns
# one map per stack; mmdet's CTResNetNeck with no deconvolution stages passes on its last
# input unchanged (its forward reads x[-1]), so the head gets the last stack's stride-4
# map, as SMOKE's head gets one map. The first stack's output is not supervised
# (CornerNet's intermediate supervision is not in the paper).
#
# Phi and image sizes. AffineResize resizes every image to `img_scale`, keeps `cam2img` of
# the ORIGINAL image and writes `trans_mat` (original image -> stride-4 map); IPDNeck's
# Phi is in pixels of `cam2img`, i.e. original-image pixels (s = Phi / f). The network
# sees the virtual camera at its input, of focal Phi_in = k * Phi with k = img_scale[0] /
# W_orig the resize factor. The six nuScenes cameras are all 1600 x 900, so k = 0.56 and
# Phi_in = 560 px for every camera: one virtual camera (front f = 1266 -> s = 0.79,
# zoom-out; rear f = 809 -> s = 1.24, zoom-in). Cameras of DIFFERENT image sizes resized
# to one img_scale get different k and so different Phi_in: keep Phi_in fixed by setting
# Phi = Phi_in / k for them (what the zero-shot KITTI config does) or by resizing all of
# them by the same k.
#
# Input size (ours; the paper does not give it): 896 x 512 (k = 0.56, the 1600 x 900 image
# fills the width, 4 px bands of padding above and below), about CenterNet's nuScenes
# input, multiples of 128 for the hourglass and within a V100's memory at 4 images a GPU.
#
# Priors (a required step): SMOKE's regression priors, base_depth = (mean, std) of the
# boxes' depth and base_dims = mean (l, h, w) per class, are statistics of the training
# infos, read from the JSON that
#     mono3d-ipd3d-priors data/nuscenes/nuscenes_infos_train.pkl \
#         --classes car truck trailer bus construction_vehicle bicycle motorcycle \
#                   pedestrian traffic_cone barrier \
#         --json data/nuscenes/ipd3d_smoke_priors_train.json
# writes (all six cameras' `cam_instances`); IPD3D_NUS_PRIORS=<file> points elsewhere.
# Without that file, or with other classes, this config (and every config inheriting it)
# does not parse. No published nuScenes statistics fit SMOKECoder: upstream's nuScenes
# PGD config has ten per-class depth priors where SMOKE has one, and its bicycle dims
# repeat construction_vehicle's (see projects/IPD3D/README.md, "Priors"). The zero-shot
# KITTI test needs the file the checkpoint was trained with.
#
# Evaluation: NuScenesMetric (mAP / NDS; it reads velocity columns, hence
# test_cfg.pred_box_dim=9 with zero velocity, SMOKE predicts none) and CameraGroupMetric
# (AP / ATE / ASE / AOE for the "Front & Side" and "Rear" cameras, Table III).
_base_ = ['mmdet3d::_base_/datasets/nus-mono3d.py', 'mmdet3d::_base_/default_runtime.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)
# The package's constants, imported as modules: mmengine drops modules from a config's
# variables (a name bound to a value would become a config key). Imports must follow
# `_base_`, which makes mmengine read this file as an old-style config; while it runs the
# file, mmengine binds `_base_` to the merged bases (`_base_.class_names` below).
from mono3d_plugins import ipd3d  # noqa: E402
from mono3d_plugins.evaluation import camera_group_metric  # noqa: E402
from mono3d_plugins.ipd3d import priors as ipd3d_priors  # noqa: E402

data_root = 'data/nuscenes/'
class_names = _base_.class_names  # the 10 nuScenes detection classes, upstream's order
# CBGS' six groups
class_groups = [list(group) for group in ipd3d.NUSCENES_CLASS_GROUPS]
virtual_focal = 1000.0  # Phi (Sec. IV-B c), original-image pixels
smoke_priors_file = '{{$IPD3D_NUS_PRIORS:data/nuscenes/ipd3d_smoke_priors_train.json}}'
img_scale = (896, 512)

model = dict(
    type='IPD3D',
    data_preprocessor=dict(
        type='Det3DDataPreprocessor',
        mean=[123.675, 116.28, 103.53],
        std=[58.395, 57.12, 57.375],
        bgr_to_rgb=True,
        pad_size_divisor=128),
    backbone=dict(
        type='mmdet.HourglassNet',
        downsample_times=5,
        num_stacks=2,
        stage_channels=(256, 256, 384, 384, 384, 512),
        stage_blocks=(2, 2, 2, 2, 2, 4),
        norm_cfg=dict(type='BN', requires_grad=True)),
    neck=dict(
        type='mmdet.CTResNetNeck',
        in_channels=256,
        num_deconv_filters=(),
        num_deconv_kernels=(),
        use_dcn=False),
    # the paper centres the scaling on the image centre (Sec. III-B 2)
    ipd_neck=dict(type='IPDNeck', virtual_focal=virtual_focal, center='image_center'),
    bbox_head=dict(
        type='IPD3DHead',
        num_classes=10,
        in_channels=256,
        feat_channels=256,
        cls_branch=(256, ),
        reg_branch=((256, ), ),
        class_names=class_names,
        class_groups=class_groups,
        use_orc=True,
        orc_score=True,
        loss_orc=dict(type='ORCLoss', normalize='image', loss_weight=1.0),
        # enlarged positives: the paper gives no value; ours
        gaussian_radius_scale=2.0,
        min_radius=1,
        # the training infos' statistics (see the header)
        bbox_coder=ipd3d_priors.smoke_coder_from_file(smoke_priors_file, class_names)),
    train_cfg=None,
    test_cfg=dict(topk=100, local_maximum_kernel=3, max_per_img=100, score_thr=0.25,
                  pred_box_dim=9))

# SMOKE's pipelines of the package's `_base_/pipelines/smoke-mono3d.py` at 896 x 512, written
# out: nus-mono3d.py defines `train_pipeline`, and mmengine refuses a second base defining it
# (tests/test_package.py keeps the two equal)
backend_args = None
train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
    dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
    dict(type='Pack3DDetInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
               'centers_2d', 'depths']),
]
test_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
    dict(type='Pack3DDetInputs', keys=['img']),
]
# the upstream nus-mono3d base with the checked dataset class and SMOKE's AffineResize
# (the base's Resize writes no trans_mat, which SMOKE-style heads need)
train_dataloader = dict(
    batch_size=4,
    num_workers=4,
    dataset=dict(type='NuScenesMono3DDataset', pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(type='NuScenesMono3DDataset', pipeline=test_pipeline))
test_dataloader = val_dataloader

val_evaluator = [
    dict(type='NuScenesMetric', data_root=data_root,
         ann_file=data_root + 'nuscenes_infos_val.pkl', metric='bbox',
         backend_args=backend_args),
    # the devkit's detection ranges
    dict(type='CameraGroupMetric', class_range=dict(camera_group_metric.NUSCENES_CLASS_RANGE)),
]
test_evaluator = val_evaluator

# schedule (Sec. IV-B b): SGD 2.5e-4, momentum 0.9, wd 1e-4, 24 epochs, x0.1 at 12 and 20
max_epochs = 24
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
param_scheduler = [
    dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True, milestones=[12, 20],
         gamma=0.1)
]
optim_wrapper = dict(
    type='OptimWrapper',
    optimizer=dict(type='SGD', lr=2.5e-4, momentum=0.9, weight_decay=1e-4),
    clip_grad=None)
# batch 32 = 8 GPUs x 4 images
auto_scale_lr = dict(enable=False, base_batch_size=32)
default_hooks = dict(checkpoint=dict(type='CheckpointHook', interval=1, max_keep_ckpts=3))
