# CPU-sized baseline for the cross-camera experiments (IPD3D Fig. 1 / Table III in
# miniature): upstream SMOKE (SMOKEMono3D + SMOKEMono3DHead + SMOKECoder with its KITTI
# priors, which the synthetic KITTI-class sizes follow), ResNet-18 + mmdet's CenterNet
# deconvolution neck without DCN (the package's CPU model base
# `_base_/models/smoke_res18-ctneck.py`), SMOKE's pipelines (`_base_/pipelines/smoke-mono3d.py`)
# at a 512 x 288 input, trained on the synthetic world's nuScenes FRONT camera (1600 x 900,
# f = 1266 px) and tested on the front and the REAR camera (1600 x 900, f = 809 px), whose
# focal length it never saw.
# `./ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py` is this config + IPD only.
#
# Data: mono3d_plugins.synthetic (KITTI taxonomy; per-camera KITTI-style infos loaded by
# KittiMono3DDataset), generated with
#     mono3d-synth --out data/synthetic --frames 200 --val-frames 50 --cameras nus_front,nus_rear
# or MONO3D_SYNTH_ROOT pointing at such a folder (with a trailing '/').
# Validation: front camera, KittiMetric + CameraGroupMetric. Test (tools/test.py): front
# and rear val images together, CameraGroupMetric per camera (AP, ATE / ASE / AOE, depth
# errors).
# `./_base_` links the package's configs/_base_ (mono3d_plugins::_base_): a relative base,
# unlike a `mono3d_plugins::` one, adds no `_scope_` tag to the dicts it brings.
_base_ = ['./_base_/models/smoke_res18-ctneck.py',
          'mmdet3d::_base_/default_runtime.py',
          './_base_/pipelines/smoke-mono3d.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
class_names = ['Pedestrian', 'Cyclist', 'Car']
metainfo = dict(classes=class_names)
input_modality = dict(use_lidar=False, use_camera=True)
camera_groups = dict(front=['nus_front'], rear=['nus_rear'])
img_scale = (512, 288)

# the package's SMOKE pipelines at this input size
train_pipeline = [
    dict(step, img_scale=img_scale) if step.type == 'AffineResize' else step
    for step in _base_.train_pipeline
]
test_pipeline = [
    dict(step, img_scale=img_scale) if step.type == 'AffineResize' else step
    for step in _base_.test_pipeline
]

front_val = dict(type='KittiMono3DDataset', data_root=data_root,
                 ann_file='nus_front_infos_val.pkl', data_prefix=dict(img='images/nus_front'),
                 pipeline=test_pipeline, modality=input_modality, metainfo=metainfo,
                 test_mode=True, box_type_3d='Camera', backend_args=_base_.backend_args)
rear_val = dict(front_val, ann_file='nus_rear_infos_val.pkl',
                data_prefix=dict(img='images/nus_rear'))
train_dataloader = dict(
    batch_size=4,
    num_workers=1,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(front_val, ann_file='nus_front_infos_train.pkl', pipeline=train_pipeline,
                 test_mode=False))
val_dataloader = dict(
    batch_size=1,
    num_workers=1,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=front_val)
test_dataloader = dict(val_dataloader,
                       dataset=dict(type='ConcatDataset', datasets=[front_val, rear_val]))
val_evaluator = [
    dict(type='KittiMetric', ann_file=data_root + 'nus_front_infos_val.pkl', metric='bbox',
         backend_args=_base_.backend_args),
    dict(type='CameraGroupMetric', camera_groups=camera_groups, with_all=False),
]
test_evaluator = [dict(type='CameraGroupMetric', camera_groups=camera_groups, with_all=False)]

max_epochs = 12
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
param_scheduler = [
    dict(type='LinearLR', start_factor=0.1, by_epoch=False, begin=0, end=50),
    dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True,
         milestones=[int(max_epochs * 0.8)], gamma=0.1),
]
optim_wrapper = dict(type='OptimWrapper', optimizer=dict(type='Adam', lr=1e-3),
                     clip_grad=dict(max_norm=35.0))

default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=max_epochs))
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
