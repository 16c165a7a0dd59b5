# KITTI object detection (the paper's KITTI detection setting, Table II: PR fusion, single
# images): TrackletDataset on mmdet3d's KITTI infos (tools/create_data.py kitti; the
# 3712 / 3769 split the benchmark of Zhu & Fang uses), Car only, ground-truth 2D boxes,
# num_prev_frames = 0. Dense depth: data/kitti/training/depth_2/<image>.png (depth * 256,
# e.g. a depth network's outputs), or a depth network in the model.
_base_ = ['./tracklet-pipelines.py']

dataset_type = 'TrackletDataset'
data_root = 'data/kitti/'
class_names = ['Car']
dataset = dict(type=dataset_type, data_root=data_root, source='kitti_det',
               data_prefix=dict(img='training/image_2'), depth_dir='../depth_2',
               num_prev_frames=0, metainfo=dict(classes=class_names))
train_dataloader = dict(
    batch_size=8, num_workers=4, persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**dataset, ann_file='kitti_infos_train.pkl', pipeline=_base_.train_pipeline))
val_dataloader = dict(
    batch_size=8, num_workers=4, persistent_workers=True, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**dataset, ann_file='kitti_infos_val.pkl', pipeline=_base_.test_pipeline,
                 test_mode=True))
test_dataloader = val_dataloader
val_evaluator = dict(type='ObjectDepthMetric', gt_depth='box_center', depth_range=(0.0, 80.0))
test_evaluator = val_evaluator
