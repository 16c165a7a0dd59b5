# PR fusion, KITTI detection setting (Jing et al., 2022, Table II: "Ours (PR)"; single images,
# so no tracklet): ResNet-50 RGB RoI features fused with the pseudo-LiDAR feature (Eq. 5),
# ground-truth 2D boxes, Car. Schedule: ours
# (./_base_/schedules/adamw-20e.py).
_base_ = ['mmdet3d::_base_/default_runtime.py', './_base_/models/prt-fusion_r50.py',
          './_base_/datasets/tracklet-kitti-det.py', './_base_/schedules/adamw-20e.py']

num_prev_frames = 0
model = dict(head=dict(mode='pr', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
default_hooks = dict(checkpoint=dict(interval=5))
