# The quickstart's model: this package's IPD3D detector (IPD3D + IPD3DHead with the ORC
# branch), with IPD at the image level (VirtualCameraTransform, IPD3D Sec. III-B), sized to
# learn within minutes on a 2-core CPU. It trains on the synthetic world's KITTI-preset
# camera (f = 721.5 px, 1242 x 375) and is tested there and on a camera it never saw.
#
# - IPD: every image is resampled into a virtual camera of focal Phi = 721.5377 px, the
#   training camera's own, about its principal point: training images pass unchanged
#   (s = 1) and an unseen camera of focal f is scaled by s = Phi / f, so the network sees
#   objects of every camera at the apparent size it learnt depth from.
# - Network: ResNet-18 at half width (base_channels 32), all four stages (strides 4-32)
#   into mmdet3d's DLANeck, the deep-layer-aggregation upsampling of SMOKE and IPD3D, without
#   DCN (mmcv's CPU DCN is very slow): the stride-4 map the head reads then keeps the image
#   detail of the early stages. With mmdet's CenterNet neck on the stride-32 features alone
#   (`./ipd3d_res18-ctneck_1xb8-cpu_synthetic-kitti-mono3d.py`; a 10 x 3 map at this input)
#   the projected centres and depths are too coarse for IoU 0.7: measured, two seeds, 800
#   iterations, same worlds (benchmarks/results/quickstart_neck.md), Car 2D AP40 28.6 / 25.4
#   with that neck, 48.2 / 57.9 with this one. 64-channel SMOKE branches on the neck's 32
#   channels, no ImageNet weights (none offline); one class group (KITTI classes); enlarged
#   positives (min_radius 2, IPD3D Table II row 2).
# - Orientation: IPD3DHead's direct orientation loss (loss_ori, L1 on the normalised (sin, cos)
#   against the encoding of the true observation angle, weight 1), which neither SMOKE nor IPD3D
#   has: with SMOKE's corner loss alone the yaw is not learnt and the projected boxes miss
#   IoU 0.7 (benchmarks/results/quickstart_error_budget.md). Measured with the CenterNet
#   neck, two seeds, 800 iterations, same worlds
#   (benchmarks/results/quickstart_orientation_loss.md): Car 2D AP40 3.0 / 5.0 without,
#   28.6 / 25.4 with it (weight 3: 18.2 / 16.4,
#   benchmarks/results/quickstart_orientation_loss_weight3.md).
# - Data and schedule: 1280 training frames, 5 epochs = 800 iterations of batch 8 (each
#   frame seen about 5 times), input 320 x 96 (scale 0.26 of the 1242 x 375 camera), Adam lr
#   4e-3 with a warm-up and a cosine decay over the run, an EMA of the weights (mmengine's
#   EMAHook, momentum 0.01; checkpoints hold the averaged weights), no flip augmentation
#   beyond SMOKE's. Measured, two seeds, 800 iterations, same held-out frames: 320 frames
#   seen 20 times give Car 2D AP40 53.1 / 53.4, 640 frames 70.5 / 68.5, 1280 frames
#   72.4 / 76.0 (benchmarks/results/quickstart_frames.md); without the EMA (320 frames)
#   48.2 / 57.9, the same mean, a wider spread (benchmarks/results/quickstart_neck_ema.md).
#   Input, batch and lr were chosen by a learning curve on the quickstart's world with the
#   CenterNet neck (benchmarks/results/quickstart_learning_curve.md: batch 8 beat batch 4 at
#   equal compute); 800 iterations are what the quickstart's 10-minute budget holds on 2 idle
#   cores (~2 iterations per second).
#
# Data: mono3d-quickstart writes it; or `mono3d-synth --out data/synthetic --cameras kitti`
# and MONO3D_SYNTH_ROOT (with a trailing '/').
_base_ = ['../_base_/models/smoke_res18-ctneck.py', 'mmdet3d::_base_/default_runtime.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
synth_camera = 'kitti'
class_names = ['Pedestrian', 'Cyclist', 'Car']
metainfo = dict(classes=class_names)
input_modality = dict(use_lidar=False, use_camera=True)
img_scale = (320, 96)
virtual_focal = 721.5377

# the CPU SMOKE model of the base at half width with the DLA neck, this package's detector and
# head
model = dict(
    type='IPD3D',
    backbone=dict(base_channels=32, out_indices=(0, 1, 2, 3)),
    neck=dict(_delete_=True, type='DLANeck', in_channels=[32, 64, 128, 256], start_level=0,
              end_level=4, norm_cfg=dict(type='BN'), use_dcn=False),
    bbox_head=dict(
        type='IPD3DHead',
        in_channels=32,
        feat_channels=32,
        cls_branch=(64, ),
        reg_branch=((64, ), ),
        class_names=class_names,
        class_groups=None,
        use_orc=True,
        loss_ori=dict(type='mmdet.L1Loss', loss_weight=1.0),
        min_radius=2))

backend_args = None
# Pack3DDetInputs' default meta_keys + 'ipd_affine' (mono3d_plugins.ipd3d.IPD_META_KEYS): IPD3D
# maps its 2D outputs back to the real camera with it
meta_keys = ('img_path', 'ori_shape', 'img_shape', 'lidar2img', 'depth2img', 'cam2img',
             'pad_shape', 'scale_factor', 'flip', 'pcd_horizontal_flip', 'pcd_vertical_flip',
             'box_mode_3d', 'box_type_3d', 'img_norm_cfg', 'num_pts_feats', 'pcd_trans',
             'sample_idx', 'pcd_scale_factor', 'pcd_rotation', 'pcd_rotation_angle',
             'lidar_path', 'transformation_3d_flow', 'trans_mat', 'affine_aug',
             'sweep_img_metas', 'ori_cam2img', 'cam2global', 'crop_offset', 'img_crop_offset',
             'resize_img_shape', 'lidar2cam', 'ori_lidar2img', 'num_ref_frames',
             'num_views', 'ego2global', 'axis_align_matrix', 'ipd_affine')
virtual_camera = dict(type='VirtualCameraTransform', virtual_focal=virtual_focal,
                      center='principal_point')
load_image = dict(type='LoadImageFromFileMono3D', backend_args=backend_args)
load_annotations = dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                        with_attr_label=False, with_bbox_3d=True, with_label_3d=True,
                        with_bbox_depth=True)
flip = dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5)
resize = dict(type='AffineResize', img_scale=img_scale, down_ratio=4)
pack_train = dict(type='Pack3DDetInputs', meta_keys=meta_keys,
                  keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
                        'centers_2d', 'depths'])
pack_test = dict(type='Pack3DDetInputs', keys=['img'], meta_keys=meta_keys)
train_pipeline = [load_image, load_annotations, virtual_camera, flip, resize, pack_train]
test_pipeline = [load_image, virtual_camera, resize, pack_test]

synth_data = dict(type='KittiMono3DDataset', data_root=data_root, modality=input_modality,
                  metainfo=metainfo, box_type_3d='Camera', backend_args=backend_args,
                  data_prefix=dict(img=f'images/{synth_camera}'))
train_dataloader = dict(
    batch_size=8,
    num_workers=1,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_train.pkl',
                 pipeline=train_pipeline, test_mode=False))
val_dataloader = dict(
    batch_size=1,
    num_workers=1,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_val.pkl',
                 pipeline=test_pipeline, test_mode=True))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='KittiMetric', ann_file=data_root + f'{synth_camera}_infos_val.pkl',
         metric='bbox', backend_args=backend_args),
    dict(type='CameraGroupMetric', camera_groups={synth_camera: [synth_camera]},
         with_all=False, tp_error_mode='mean'),
]
test_evaluator = val_evaluator

max_epochs = 5
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=40),
    dict(type='CosineAnnealingLR', by_epoch=True, begin=0, end=max_epochs, eta_min=5e-5,
         convert_to_iter_based=True),
]
optim_wrapper = dict(type='OptimWrapper',
                     optimizer=dict(type='Adam', lr=4e-3), clip_grad=dict(max_norm=35.0))

default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=max_epochs))
custom_hooks = [dict(type='EMAHook', ema_type='ExponentialMovingAverage', momentum=0.01,
                     update_buffers=True)]
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
