# GAC3D-E2E (thesis Sec. 5.3, Table 7.3): the guidance comes from an internal depth branch on
# the neck features (3x3 -> ReLU -> 1x1 -> sigmoid * 80 m, then depth_net), so no external
# depth map is needed. Unlike the reference (which puts no loss on it), the branch is
# supervised with the KITTI Velodyne points projected into the image (masked L1 on the cells
# that have a point), an option of DepthGuidance (set loss_depth=None for the reference).
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py']

model = dict(depth_guidance=dict(type='DepthGuidance', mode='e2e', in_channels=256, stride=4,
                                 loss_depth=dict(type='mmdet.L1Loss', loss_weight=1.0)))

# the GAC3D pipelines with the depth targets projected from the Velodyne points instead of a
# depth map; testing needs no depth: the plain SMOKE test pipeline
train_pipeline = [
    dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4,
         backend_args=_base_.backend_args),
    *(dict(type='ProjectLidarDepth') if step.type == 'LoadDepthMap' else step
      for step in _base_.train_pipeline),
]
test_pipeline = [
    dict(step, type=dict(AffineResizeWithDepth='AffineResize',
                         PackGAC3DInputs='Pack3DDetInputs').get(step.type, step.type))
    for step in _base_.test_pipeline if step.type != 'LoadDepthMap'
]
train_dataloader = dict(dataset=dict(
    pipeline=train_pipeline, data_prefix=dict(img='training/image_2', pts='training/velodyne'),
    modality=dict(use_lidar=True, use_camera=True)))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
