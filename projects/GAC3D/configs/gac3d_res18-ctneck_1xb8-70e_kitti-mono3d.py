# GAC3D on KITTI (thesis Ch. 5-6, Table 11.1): ResNet-18 + CenterNet deconvolution neck
# (mmdet's CTResNetNeck, 256-256-256; the thesis' ResNet-18 network has no deformable layer,
# so neither has this one; mmdet's neck adds a 3x3 before each deconvolution), the
# 1x1 `transfer` to 128 channels, seven depth-adaptive branches (PAC 3x3 128 -> 64 -> ReLU
# -> 1x1), guidance from an external dense depth map (`depth_net` 1-16-32-64-1), the
# geometric ground guide at inference; 3 classes, input 1280 x 384, output stride 4.
#
# Depth maps: 16-bit PNG, depth * 256, one per image, in `training/depth_2/<idx>.png` (the
# layout of KITTI's depth-completion maps; any monocular depth estimator's output written
# that way works, the thesis uses DORN-like maps). Schedule (the thesis text is silent; ours):
# CenterNet's KITTI schedule, Adam 1.25e-4 on batch 8, 70 epochs, x0.1 at 45 and 60, with the
# position / 3D-confidence losses ramped in by GAC3DLossRampHook.
_base_ = ['mmdet3d::_base_/datasets/kitti-mono3d.py', 'mmdet3d::_base_/default_runtime.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

class_names = ['Pedestrian', 'Cyclist', 'Car']
img_scale = (1280, 384)
depth_prefix = 'training/depth_2'
data_root = 'data/kitti/'
backend_args = None

model = dict(
    type='GAC3D',
    data_preprocessor=dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32),
    backbone=dict(type='mmdet.ResNet', depth=18, num_stages=4, out_indices=(3, ),
                  norm_cfg=dict(type='BN', requires_grad=True), norm_eval=False,
                  style='pytorch',
                  init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet18')),
    neck=dict(type='mmdet.CTResNetNeck', in_channels=512, num_deconv_filters=(256, 256, 256),
              num_deconv_kernels=(4, 4, 4), use_dcn=False),
    depth_guidance=dict(type='DepthGuidance', mode='external', stride=4),
    bbox_head=dict(
        type='GAC3DHead',
        num_classes=3,
        in_channels=256,
        transfer_channels=128,
        feat_channels=64,
        use_pac=True,
        pac_cfg=dict(kernel_type='gaussian', normalize=False),
        rotation_coder=dict(type='MultiBinAlphaCoder'),
        ground_guide=dict(type='GroundGuide', camera_height=1.65, height_source='extrinsics',
                          lidar_height_above_ground=1.73, on_degenerate='nan')),
    train_cfg=None,
    test_cfg=dict(topk=100, local_maximum_kernel=3, score_thr=0.05))

# SMOKE's KITTI pipelines (the package's `_base_/pipelines/smoke-mono3d.py` + RandomShiftScale)
# with the depth map loaded and carried through flip and resize, written out: kitti-mono3d.py
# defines `train_pipeline`, and mmengine refuses a second base defining it
# (tests/test_package.py keeps the two equal)
train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadDepthMap', depth_prefix=depth_prefix, data_root=data_root),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    dict(type='RandomFlip3DWithDepth', flip_ratio_bev_horizontal=0.5),
    dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=0.3),
    dict(type='AffineResizeWithDepth', img_scale=img_scale, down_ratio=4),
    dict(type='PackGAC3DInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
               'centers_2d', 'depths']),
]
test_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadDepthMap', depth_prefix=depth_prefix, data_root=data_root),
    dict(type='AffineResizeWithDepth', img_scale=img_scale, down_ratio=4),
    dict(type='PackGAC3DInputs', keys=['img']),
]

train_dataloader = dict(
    batch_size=8, num_workers=4,
    dataset=dict(type='KittiMono3DDataset', data_root=data_root, pipeline=train_pipeline))
val_dataloader = dict(
    dataset=dict(type='KittiMono3DDataset', data_root=data_root, pipeline=test_pipeline))
test_dataloader = val_dataloader

max_epochs = 70
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=5)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
param_scheduler = [
    dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True, milestones=[45, 60],
         gamma=0.1)
]
optim_wrapper = dict(type='OptimWrapper', optimizer=dict(type='Adam', lr=1.25e-4),
                     clip_grad=dict(max_norm=35.0))
custom_hooks = [dict(type='GAC3DLossRampHook')]
auto_scale_lr = dict(enable=False, base_batch_size=8)
