# PRT fusion (n = 1) sized for a 2-core CPU on the synthetic ego sequences
# (mono3d_plugins.synthetic.ego_sequences: moving ego and objects, poses, rendered depth; 320 x 97
# images): the model of ./_base_/models/prt-fusion_r50.py with a 16-wide ResNet-18 (3 stages,
# stride 16, from scratch: no ImageNet weights offline), 16 x 16 pseudo-LiDAR patches, 64-wide
# fusion layers and the box geometry appended to the RGB RoI feature (box_geometry, not in the
# paper: at 5 x 5 RoIs of a tiny from-scratch backbone the pooled feature alone carries little
# of the box's scale). The dense depth is the rendered depth made an estimate by AddDepthNoise
# (10 % smooth log-depth error per frame, independent across frames, 2 % per pixel).
# Data: mono3d_plugins.synthetic.ego_sequences.generate_sequences(root), or point
# MONO3D_PRT_SYNTH_ROOT at an existing output folder. Train / test with mmdet3d's tools.
_base_ = ['mmdet3d::_base_/default_runtime.py', './_base_/models/prt-fusion_r50.py']

data_root = '{{$MONO3D_PRT_SYNTH_ROOT:data/prt_synthetic/}}'
num_prev_frames = 1
depth_noise = dict(type='AddDepthNoise', relative_std=0.1, pixel_std=0.02, correlation_px=16,
                   seed=0)

model = dict(
    data_preprocessor=dict(pad_size_divisor=16),
    backbone=dict(_delete_=True, type='mmdet.ResNet', depth=18, base_channels=16, num_stages=3,
                  out_indices=(2, ), strides=(1, 2, 2), dilations=(1, 1, 1),
                  norm_cfg=dict(type='BN', requires_grad=True), norm_eval=False,
                  style='pytorch'),
    head=dict(
        num_prev_frames=num_prev_frames,
        pl_encoder=dict(grid_size=(16, 16), channels=(32, 64, 128)),
        roi_extractor=dict(roi_layer=dict(output_size=5), out_channels=64,
                           featmap_strides=[16]),
        rgb_channels=64, temporal_channels=64, fused_channels=64, box_geometry=True))

pipeline = [
    dict(type='LoadImageFromFileMono3D'),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_bbox_3d=True,
         with_label_3d=True, with_bbox_depth=True),
    dict(type='LoadTrackletDepth', depth_scale=256.0),
    depth_noise,
    dict(type='PackTrackletInputs'),
]
dataset = dict(type='TrackletDataset', data_root=data_root, data_prefix=dict(img='training'),
               num_prev_frames=num_prev_frames, association='gt',
               metainfo=dict(classes=['Car']), pipeline=pipeline)
train_dataloader = dict(
    batch_size=4, num_workers=0, persistent_workers=False,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**dataset, ann_file='tracklet_infos_train.pkl'))
val_dataloader = dict(
    batch_size=4, num_workers=0, persistent_workers=False, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**dataset, ann_file='tracklet_infos_val.pkl', test_mode=True))
test_dataloader = val_dataloader
val_evaluator = dict(type='ObjectDepthMetric', gt_depth='box_center', depth_range=(0.0, 80.0))
test_evaluator = val_evaluator

max_epochs = 20
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
optim_wrapper = dict(optimizer=dict(lr=1e-3))
param_scheduler = [dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True,
                        milestones=[int(max_epochs * 0.8)], gamma=0.1)]
default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=max_epochs))
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
