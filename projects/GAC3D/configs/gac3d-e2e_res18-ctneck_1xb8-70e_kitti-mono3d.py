# GAC3D-E2E (thesis Sec. 5.3, Table 7.3): the guidance comes from an internal depth branch on
# the neck features (3x3 -> ReLU -> 1x1 -> sigmoid * 80 m, then depth_net), so no external
# depth map is needed. Unlike the reference (which puts no loss on it), the branch is
# supervised with the KITTI Velodyne points projected into the image (masked L1 on the cells
# that have a point), an option of DepthGuidance (set loss_depth=None for the reference).
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py']

model = dict(depth_guidance=dict(type='DepthGuidance', mode='e2e', in_channels=256, stride=4,
                                 loss_depth=dict(type='mmdet.L1Loss', loss_weight=1.0)))

backend_args = None
img_scale = (1280, 384)
train_pipeline = [
    dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4,
         backend_args=backend_args),
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='ProjectLidarDepth'),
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
    dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
    dict(type='Pack3DDetInputs', keys=['img']),
]
train_dataloader = dict(dataset=dict(
    pipeline=train_pipeline, data_prefix=dict(img='training/image_2', pts='training/velodyne'),
    modality=dict(use_lidar=True, use_camera=True)))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
