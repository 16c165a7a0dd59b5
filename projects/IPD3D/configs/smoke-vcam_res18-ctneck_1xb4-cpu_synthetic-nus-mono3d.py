# `./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py` + IPD at the IMAGE level
# (IPD3D Sec. III-B: "can be inserted either at the image level or the feature level"):
# VirtualCameraTransform resamples every image into the virtual camera (Phi = 1000 px of
# the original image, about the image centre as the paper) before AffineResize, so the
# backbone itself sees every camera at one focal length. Model and head: upstream SMOKE,
# unchanged. The cross-camera benchmark compares it with the feature-level IPDNeck.
_base_ = ['./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py']

virtual_camera = dict(type='VirtualCameraTransform', virtual_focal=1000.0,
                      center='image_center')
# the baseline's pipelines with the virtual camera right after loading (the annotations in
# training, the image in testing), before flip and resize (mmengine binds `_base_` to the
# base config while it runs this file)
train_pipeline = [
    out for step in _base_.train_pipeline
    for out in ((step, virtual_camera) if step.type == 'LoadAnnotations3D' else (step, ))
]
test_pipeline = [
    out for step in _base_.test_pipeline
    for out in ((step, virtual_camera) if step.type == 'LoadImageFromFileMono3D' else (step, ))
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = dict(dataset=dict(datasets=[dict(pipeline=test_pipeline),
                                              dict(pipeline=test_pipeline)]))
