# Synthetic world v1, KITTI-like camera (mono3d_plugins.synthetic), loaded by the
# upstream KittiDataset machinery through KittiMono3DDataset (same behaviour plus
# input checks). Generate the data with
#     mono3d-synth --out data/synthetic --frames 200 --val-frames 50 --cameras kitti
# or point MONO3D_SYNTH_ROOT at an existing output folder. Pipelines: SMOKE's, 1280 x 384
# (../pipelines/smoke-mono3d.py).
_base_ = ['../pipelines/smoke-mono3d.py']

dataset_type = 'KittiMono3DDataset'
data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
synth_camera = 'kitti'
class_names = ['Pedestrian', 'Cyclist', 'Car']
input_modality = dict(use_lidar=False, use_camera=True)
metainfo = dict(classes=class_names)

train_dataloader = dict(
    batch_size=4,
    num_workers=1,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file=f'{synth_camera}_infos_train.pkl',
        data_prefix=dict(img=f'images/{synth_camera}'),
        pipeline=_base_.train_pipeline,
        modality=input_modality,
        load_type='fov_image_based',
        test_mode=False,
        metainfo=metainfo,
        box_type_3d='Camera',
        backend_args=_base_.backend_args))
val_dataloader = dict(
    batch_size=1,
    num_workers=1,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        ann_file=f'{synth_camera}_infos_val.pkl',
        data_prefix=dict(img=f'images/{synth_camera}'),
        pipeline=_base_.test_pipeline,
        modality=input_modality,
        load_type='fov_image_based',
        metainfo=metainfo,
        test_mode=True,
        box_type_3d='Camera',
        backend_args=_base_.backend_args))
test_dataloader = val_dataloader

val_evaluator = dict(
    type='KittiMetric',
    ann_file=data_root + f'{synth_camera}_infos_val.pkl',
    metric='bbox',
    backend_args=_base_.backend_args)
test_evaluator = val_evaluator
