# PRT fusion (n = 1) sized for a 2-core CPU on the synthetic ego sequences
# (./_base_/datasets/tracklet-synthetic-ego-seq.py: moving ego and objects, poses, rendered
# depth made an estimate by AddDepthNoise; 320 x 97 images): the model of
# ./_base_/models/prt-fusion_r50.py with a 16-wide ResNet-18 (3 stages, stride 16, from
# scratch: no ImageNet weights offline), 16 x 16 pseudo-LiDAR patches, 64-wide fusion layers
# and the box geometry appended to the RGB RoI feature (box_geometry, not in the paper: at
# 5 x 5 RoIs of a tiny from-scratch backbone the pooled feature alone carries little of the
# box's scale). Schedule: ./_base_/schedules/adamw-20e.py at lr 1e-3.
# Data: see the dataset base (or point MONO3D_PRT_SYNTH_ROOT at a generated folder).
_base_ = ['mmdet3d::_base_/default_runtime.py', './_base_/models/prt-fusion_r50.py',
          './_base_/datasets/tracklet-synthetic-ego-seq.py', './_base_/schedules/adamw-20e.py']

num_prev_frames = 1
model = dict(
    data_preprocessor=dict(pad_size_divisor=16),
    backbone=dict(_delete_=True, type='mmdet.ResNet', depth=18, base_channels=16, num_stages=3,
                  out_indices=(2, ), strides=(1, 2, 2), dilations=(1, 1, 1),
                  norm_cfg=dict(type='BN', requires_grad=True), norm_eval=False,
                  style='pytorch'),
    head=dict(
        mode='prt', num_prev_frames=num_prev_frames,
        pl_encoder=dict(grid_size=(16, 16), channels=(32, 64, 128)),
        roi_extractor=dict(roi_layer=dict(output_size=5), out_channels=64,
                           featmap_strides=[16]),
        rgb_channels=64, temporal_channels=64, fused_channels=64, box_geometry=True))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader

train_cfg = dict(val_interval=20)
optim_wrapper = dict(optimizer=dict(lr=1e-3))
default_hooks = dict(logger=dict(type='LoggerHook', interval=10),
                     checkpoint=dict(type='CheckpointHook', interval=20))
env_cfg = dict(dist_cfg=dict(backend='gloo'))
randomness = dict(seed=0)
