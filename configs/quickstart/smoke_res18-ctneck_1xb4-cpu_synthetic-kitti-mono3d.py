# The quickstart: upstream SMOKE (SMOKEMono3D + SMOKEMono3DHead + SMOKECoder, taken
# unchanged from the mmdet3d wheel) sized for a 2-core CPU: a ResNet-18 backbone with
# mmdet's CenterNet deconvolution neck (no DCN; mmcv's CPU DCN is very slow), input
# 640x192, trained from scratch on the synthetic KITTI-like world and evaluated with
# KittiMetric (CPU rotated IoU from mono3d_plugins.evaluation).
# The data: the synthetic world's KITTI-preset infos (same keys as
# `mono3d_plugins::_base_/datasets/synthetic-kitti-mono3d.py`, which composes with
# model-only bases; mmengine forbids two bases defining the same dataset keys).
_base_ = ['mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
synth_camera = 'kitti'
synth_data = dict(type='KittiMono3DDataset', data_root=data_root,
                  data_prefix=dict(img=f'images/{synth_camera}'))

img_scale = (640, 192)
model = dict(
    backbone=dict(
        _delete_=True,
        type='mmdet.ResNet',
        depth=18,
        num_stages=4,
        out_indices=(3, ),
        norm_cfg=dict(type='BN', requires_grad=True),
        norm_eval=False,
        style='pytorch',
        init_cfg=None),
    neck=dict(
        _delete_=True,
        type='mmdet.CTResNetNeck',
        in_channels=512,
        num_deconv_filters=(128, 64, 64),
        num_deconv_kernels=(4, 4, 4),
        use_dcn=False),
    bbox_head=dict(in_channels=64, feat_channels=64, cls_branch=(128, ),
                   reg_branch=((128, ), )))

# SMOKE's pipelines of `_base_/pipelines/smoke-mono3d.py` at 640 x 192, written out: the
# upstream SMOKE base defines `train_pipeline`, and mmengine refuses a second base defining
# it (tests/test_package.py keeps the two equal)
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
train_dataloader = dict(
    batch_size=4, num_workers=1,
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_train.pkl',
                 pipeline=train_pipeline))
val_dataloader = dict(
    num_workers=1,
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_val.pkl',
                 pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = dict(type='KittiMetric', ann_file=data_root + f'{synth_camera}_infos_val.pkl',
                     metric='bbox', backend_args=None)
# KITTI AP needs 3D IoU >= 0.7 (Car), which a CPU-sized budget rarely reaches; the
# nuScenes-style centre-distance metrics and depth errors show the learning before it does.
test_evaluator = [
    val_evaluator,
    dict(type='CameraGroupMetric', camera_groups=dict(kitti=[synth_camera]), with_all=False,
         tp_error_mode='mean'),
]

max_epochs = 10
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=50),
    dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True,
         milestones=[int(max_epochs * 0.8)], gamma=0.1),
]
optim_wrapper = dict(_delete_=True, type='OptimWrapper', optimizer=dict(type='Adam', lr=1e-3),
                     clip_grad=dict(max_norm=35.0))

default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=max_epochs))
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
