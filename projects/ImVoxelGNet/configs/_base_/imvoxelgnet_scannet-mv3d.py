# Multi-view ScanNet in ImVoxelNet's setting (Rukhovich et al.), the setting ImVoxelGNet's
# paper trains and evaluates in ("Implement details", "Dataset"): ResNet-50 + FPN (256 ch,
# the stride-4 map), voxel 0.16 m, n_voxels 40 x 40 x 16 centred at (0, 0, 0.5) of the
# axis-aligned depth frame (ImVoxelNet's ScanNet origin), 15 views per scene for training and
# 50 for testing at 640 x 480, ImVoxelNet's origin shift (std 0.7, 0.7, 0 m), AdamW 1e-4,
# 12 epochs, x0.1 at 8 and 11, IndoorMetric mAP@0.25 / @0.5 over the 18 classes.
# The paper's configs choose the modules (`feature_expansion`, `gip_neck`) on top of this.
_base_ = ['mmdet3d::_base_/schedules/mmdet-schedule-1x.py',
          'mmdet3d::_base_/default_runtime.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

n_voxels = [40, 40, 16]
voxel_size = 0.16
prior_generator = dict(
    type='AlignedAnchor3DRangeGenerator',
    ranges=[[-3.2, -3.2, -0.78, 3.2, 3.2, 1.78]],  # 40 x 40 x 16 voxels of 0.16 m
    rotations=[.0])
model = dict(
    type='ImVoxelGNet',
    data_preprocessor=dict(
        type='Det3DDataPreprocessor',
        mean=[123.675, 116.28, 103.53],
        std=[58.395, 57.12, 57.375],
        bgr_to_rgb=True,
        pad_size_divisor=32),
    backbone=dict(
        type='mmdet.ResNet',
        depth=50,
        num_stages=4,
        out_indices=(0, 1, 2, 3),
        frozen_stages=1,
        norm_cfg=dict(type='BN', requires_grad=False),
        norm_eval=True,
        init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet50'),
        style='pytorch'),
    neck=dict(
        type='mmdet.FPN',
        in_channels=[256, 512, 1024, 2048],
        out_channels=256,
        num_outs=4),
    # feature_expansion / gip_neck: unset (None) here, the baseline; the configs add them
    neck_3d=dict(
        type='IndoorImVoxelNeck',
        in_channels=256,
        out_channels=128,
        n_blocks=[1, 1, 1]),
    bbox_head=dict(
        type='ImVoxelHead',
        n_classes=18,
        n_levels=3,
        n_channels=128,
        n_reg_outs=7,  # upstream's head regresses a yaw; ScanNet's boxes carry yaw 0
        pts_assign_threshold=27,
        pts_center_threshold=18,
        prior_generator=prior_generator),
    prior_generator=prior_generator,
    n_voxels=n_voxels,
    coord_type='DEPTH',
    train_cfg=dict(),
    test_cfg=dict(nms_pre=1000, iou_thr=.25, score_thr=.01))

dataset_type = 'ScanNetMultiViewDataset'
data_root = 'data/scannet/'
backend_args = None

train_pipeline = [
    dict(type='LoadAnnotations3D', backend_args=backend_args),
    dict(type='MultiViewImages', n_views=15, sampling='random',
         transforms=[dict(type='LoadImageFromFile', backend_args=backend_args),
                     dict(type='Resize', scale=(640, 480), keep_ratio=True)]),
    dict(type='RandomShiftOrigin', std=(.7, .7, .0)),
    dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes_3d', 'gt_labels_3d'])
]
test_pipeline = [
    dict(type='MultiViewImages', n_views=50, sampling='even',
         transforms=[dict(type='LoadImageFromFile', backend_args=backend_args),
                     dict(type='Resize', scale=(640, 480), keep_ratio=True)]),
    dict(type='Pack3DDetInputs', keys=['img'])
]

train_dataloader = dict(
    batch_size=1,
    num_workers=4,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file='scannet_multiview_infos_train.pkl',
        pipeline=train_pipeline,
        test_mode=False,
        filter_empty_gt=True,
        box_type_3d='Depth',
        backend_args=backend_args))
val_dataloader = dict(
    batch_size=1,
    num_workers=1,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file='scannet_multiview_infos_val.pkl',
        pipeline=test_pipeline,
        test_mode=True,
        box_type_3d='Depth',
        backend_args=backend_args))
test_dataloader = val_dataloader

val_evaluator = dict(type='IndoorMetric', iou_thr=[0.25, 0.5])
test_evaluator = val_evaluator

optim_wrapper = dict(
    type='OptimWrapper',
    optimizer=dict(_delete_=True, type='AdamW', lr=0.0001, weight_decay=0.0001),
    paramwise_cfg=dict(custom_keys={'backbone': dict(lr_mult=0.1, decay_mult=1.0)}),
    clip_grad=dict(max_norm=35., norm_type=2))
param_scheduler = [
    dict(type='MultiStepLR', begin=0, end=12, by_epoch=True, milestones=[8, 11], gamma=0.1)
]
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=12, val_interval=12)
# the paper trains on four GPUs with one scene of 15 views each
auto_scale_lr = dict(enable=False, base_batch_size=4)

default_hooks = dict(checkpoint=dict(type='CheckpointHook', max_keep_ckpts=1))
find_unused_parameters = True  # only 1 of 4 FPN outputs is used
