# CPU-sized ImVoxelGNet on the synthetic rooms (mono3d-synth-rooms, then mono3d-convert
# scannet-multiview; see projects/ImVoxelGNet/README.md): the paper's modules and the
# ScanNet pipeline of ./_base_/imvoxelgnet_scannet-mv3d.py, shrunk for a CPU: ResNet-18 with
# 16 base channels (no pretraining) + a 32-channel FPN, 160 x 120 views (6 for training,
# 10 for testing), 0.2 m voxels (32 x 32 x 12 over 6.4 x 6.4 x 2.4 m from z = -0.1 m;
# rooms are at most 5.6 m wide), AdamW 1e-3 (no backbone lr multiplier: nothing is
# pretrained), 24 epochs, x0.1 at 16 and 22.
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

channels = 32
n_voxels = [32, 32, 12]  # each divisible by 4: IndoorImVoxelNeck halves it twice
prior_generator = dict(
    type='AlignedAnchor3DRangeGenerator',
    ranges=[[-3.2, -3.2, -0.1, 3.2, 3.2, 2.3]],
    rotations=[.0])
model = dict(
    backbone=dict(depth=18, base_channels=16, frozen_stages=-1,
                  norm_cfg=dict(type='BN', requires_grad=True), norm_eval=False,
                  init_cfg=None),
    neck=dict(in_channels=[16, 32, 64, 128], out_channels=channels),
    feature_expansion=dict(type='FeatureExpansion', channels=channels, mode='learnable8'),
    gip_neck=dict(type='GIPNeck', in_channels=channels, mid_channels=(16, 16)),
    neck_3d=dict(in_channels=channels, out_channels=32),
    bbox_head=dict(n_channels=32, prior_generator=prior_generator),
    prior_generator=prior_generator,
    n_voxels=n_voxels)

data_root = 'data/synthetic_rooms/'
train_pipeline = [
    dict(type='LoadAnnotations3D'),
    dict(type='MultiViewImages', n_views=6, sampling='random',
         transforms=[dict(type='LoadImageFromFile'),
                     dict(type='Resize', scale=(160, 120), keep_ratio=True)]),
    dict(type='RandomShiftOrigin', std=(.2, .2, .0)),
    dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes_3d', 'gt_labels_3d'])
]
test_pipeline = [
    dict(type='MultiViewImages', n_views=10, sampling='even',
         transforms=[dict(type='LoadImageFromFile'),
                     dict(type='Resize', scale=(160, 120), keep_ratio=True)]),
    dict(type='Pack3DDetInputs', keys=['img'])
]
train_dataloader = dict(
    batch_size=2, num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, ann_file='multiview_infos_train.pkl',
                 pipeline=train_pipeline))
val_dataloader = dict(
    num_workers=0, persistent_workers=False,
    dataset=dict(data_root=data_root, ann_file='multiview_infos_val.pkl',
                 pipeline=test_pipeline))
test_dataloader = val_dataloader

optim_wrapper = dict(optimizer=dict(lr=0.001), paramwise_cfg=dict(_delete_=True))
param_scheduler = [
    dict(type='MultiStepLR', begin=0, end=24, by_epoch=True, milestones=[16, 22], gamma=0.1)
]
train_cfg = dict(max_epochs=24, val_interval=24)
