# SMOKE's monocular pipelines, the package's one copy: upstream SMOKE's KITTI pipelines
# (`mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py`) without
# RandomShiftScale. AffineResize resizes to `img_scale` (1280 x 384, SMOKE's KITTI input),
# keeps the original `cam2img` and writes `trans_mat` (original image -> stride-4 output map),
# which SMOKE-style heads need. Test: image only.
#
# mmengine evaluates this file once, with its own sizes: a child changes a step by type,
#     train_pipeline = [dict(step, img_scale=(640, 192)) if step.type == 'AffineResize'
#                       else step for step in _base_.train_pipeline]
# (find steps by `type`, not by list index). mmengine refuses two bases defining one key:
# this file cannot sit next to a base that defines `train_pipeline`, `test_pipeline` or
# `backend_args` (upstream's dataset bases do).
backend_args = None

train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
    dict(type='AffineResize', img_scale=(1280, 384), down_ratio=4),
    dict(type='Pack3DDetInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
               'centers_2d', 'depths']),
]
test_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='AffineResize', img_scale=(1280, 384), down_ratio=4),
    dict(type='Pack3DDetInputs', keys=['img']),
]
