# GAC3D sized for a 2-core CPU on the synthetic KITTI-like world (mono3d_plugins.synthetic,
# which renders the dense depth maps the external guidance reads): the network of
# ./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py with a 128-64-64 deconvolution neck, no
# `transfer`, 64-channel branches, input 640 x 192, trained from scratch (no ImageNet
# weights offline). The ground guide reads the camera height from `lidar2cam` (the synthetic
# lidar frame is KITTI's, 1.73 m above the ground).
# Data: `mono3d-synth --out data/synthetic --cameras kitti` or MONO3D_SYNTH_ROOT.
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py']

data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
synth_camera = 'kitti'
img_scale = (640, 192)

model = dict(
    backbone=dict(init_cfg=None),
    neck=dict(num_deconv_filters=(128, 64, 64)),
    bbox_head=dict(in_channels=64, transfer_channels=None, feat_channels=64))

# the KITTI config's pipelines without RandomShiftScale, at this input size, with the depth
# maps where the synthetic world writes them (LoadDepthMap's defaults)
train_pipeline = [
    dict(type='LoadDepthMap') if step.type == 'LoadDepthMap'
    else dict(step, img_scale=img_scale) if step.type == 'AffineResizeWithDepth' else step
    for step in _base_.train_pipeline if step.type != 'RandomShiftScale'
]
test_pipeline = [
    dict(type='LoadDepthMap') if step.type == 'LoadDepthMap'
    else dict(step, img_scale=img_scale) if step.type == 'AffineResizeWithDepth' else step
    for step in _base_.test_pipeline
]
synth_data = dict(type='KittiMono3DDataset', data_root=data_root,
                  data_prefix=dict(img=f'images/{synth_camera}'))
train_dataloader = dict(
    batch_size=4, num_workers=1, persistent_workers=True,
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_train.pkl',
                 pipeline=train_pipeline))
val_dataloader = dict(
    num_workers=1, persistent_workers=True,
    dataset=dict(**synth_data, ann_file=f'{synth_camera}_infos_val.pkl',
                 pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = dict(type='KittiMetric', ann_file=data_root + f'{synth_camera}_infos_val.pkl',
                     metric='bbox', backend_args=None)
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
optim_wrapper = dict(optimizer=dict(lr=1e-3))
default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=max_epochs))
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
