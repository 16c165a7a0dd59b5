# `./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py` + IPD at the IMAGE level
# (IPD3D Sec. III-B: "can be inserted either at the image level or the feature level"):
# VirtualCameraTransform resamples every image into the virtual camera (Phi = 1000 px of
# the original image, about the image centre as the paper) before AffineResize, so the
# backbone itself sees every camera at one focal length. Model and head: upstream SMOKE,
# unchanged. The cross-camera benchmark compares it with the feature-level IPDNeck.
_base_ = ['./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py']

virtual_camera = dict(type='VirtualCameraTransform', virtual_focal=1000.0,
                      center='image_center')
backend_args = None
img_scale = (512, 288)
train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    virtual_camera,
    dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
    dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
    dict(type='Pack3DDetInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
               'centers_2d', 'depths']),
]
test_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    virtual_camera,
    dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
    dict(type='Pack3DDetInputs', keys=['img']),
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(datasets=[dict(pipeline=test_pipeline),
                                              dict(pipeline=test_pipeline)]))
