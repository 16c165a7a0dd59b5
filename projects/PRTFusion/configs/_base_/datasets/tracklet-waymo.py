# Waymo Open Dataset (the paper's main setting, Tables I, IV-VI): TrackletDataset on mmdet3d's
# kitti-format Waymo infos (tools/create_data.py waymo), front camera, vehicles, ground-truth
# 2D boxes. The infos carry ego2global and lidar2cam (cam2global = ego2global @ lidar2cam^-1)
# but no track ids: SORT on the 2D boxes associates them (the paper's predicted association).
# Dense depth: data/waymo/kitti_format/training/depth_0/<image>.png (depth * 256), or a depth
# network in the model.
_base_ = ['./tracklet-pipelines.py']

dataset_type = 'TrackletDataset'
data_root = 'data/waymo/kitti_format/'
class_names = ['Car']
dataset = dict(type=dataset_type, data_root=data_root, source='waymo', camera='CAM_FRONT',
               data_prefix=dict(img='training/image_0'), depth_dir='../depth_0',
               num_prev_frames=1, association='sort',
               metainfo=dict(classes=class_names))
train_dataloader = dict(
    batch_size=8, num_workers=4, persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**dataset, ann_file='waymo_infos_train.pkl', pipeline=_base_.train_pipeline))
val_dataloader = dict(
    batch_size=8, num_workers=4, persistent_workers=True, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**dataset, ann_file='waymo_infos_val.pkl', pipeline=_base_.test_pipeline,
                 test_mode=True))
test_dataloader = val_dataloader
val_evaluator = dict(type='ObjectDepthMetric', gt_depth='box_center', depth_range=(0.0, 80.0))
test_evaluator = val_evaluator
