# Zero-shot nuScenes -> KITTI (IPD3D Sec. IV-E 2, Table IV): the nuScenes-trained model of
# `./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py` tested on KITTI val without fine-tuning,
# KITTI AP_BEV@0.7 and AP_3D (KittiMetric, 'bbox': AP11 / AP40 for the 3 classes; on a
# machine without CUDA mono3d_plugins.evaluation installs a CPU rotated IoU). Test only:
#     python $MMDET3D/.mim/tools/test.py <this config> <checkpoint of the nuScenes config>
# (training with this file would use the KITTI virtual focal below on nuScenes).
#
# Classes: the 10 nuScenes labels become KITTI's through the detector's
# test_cfg.label_mapping (car -> Car, pedestrian -> Pedestrian, bicycle -> Cyclist; the
# other seven are dropped): [2, -1, -1, -1, -1, 1, -1, 0, -1, -1].
#
# Virtual camera. The network learnt one virtual camera at its input, of focal
# Phi_in = k_nus * Phi = (896 / 1600) * 1000 = 560 px (k = AffineResize's scale). KITTI
# images (about 1242 px wide) are resized to 1280 x 384 (SMOKE's KITTI input, a multiple of
# 128), k_kitti = 1280 / 1242, so the same Phi_in needs Phi = 560 / k_kitti = 543.4 px in
# KITTI pixels (s = 543.4 / 721.5 = 0.75: a zoom-out, the whole KITTI view is kept).
# KITTI's image widths vary (1224 - 1242 px): Phi_in is exact for 1242 px and within 1.5 %
# for the others.
_base_ = ['./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py']

nus_classes = _base_.class_names  # the training config's 10 nuScenes classes
kitti_classes = ['Pedestrian', 'Cyclist', 'Car']
zero_shot_classes = dict(car='Car', pedestrian='Pedestrian', bicycle='Cyclist')
nus_input_focal = 1000.0 * 896 / 1600
kitti_img_scale = (1280, 384)
kitti_virtual_focal = nus_input_focal * 1242 / kitti_img_scale[0]

model = dict(
    ipd_neck=dict(virtual_focal=kitti_virtual_focal),
    test_cfg=dict(
        label_mapping=[
            kitti_classes.index(zero_shot_classes[name]) if name in zero_shot_classes else -1
            for name in nus_classes
        ],
        pred_box_dim=None))  # KittiMetric: 7-D camera boxes

kitti_root = 'data/kitti/'
# the training config's test pipeline at KITTI's input size
test_pipeline = [
    dict(step, img_scale=kitti_img_scale) if step.type == 'AffineResize' else step
    for step in _base_.test_pipeline
]
test_dataloader = dict(
    batch_size=1,
    num_workers=2,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(
        _delete_=True,
        type='KittiMono3DDataset',
        data_root=kitti_root,
        ann_file='kitti_infos_val.pkl',
        data_prefix=dict(img='training/image_2'),
        pipeline=test_pipeline,
        modality=dict(use_lidar=False, use_camera=True),
        metainfo=dict(classes=kitti_classes),
        test_mode=True,
        box_type_3d='Camera',
        backend_args=_base_.backend_args))
val_dataloader = test_dataloader
test_evaluator = [
    dict(type='KittiMetric', ann_file=kitti_root + 'kitti_infos_val.pkl', metric='bbox',
         backend_args=_base_.backend_args)
]
val_evaluator = test_evaluator
