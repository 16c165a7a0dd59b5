# PRT fusion, Waymo Open Dataset setting (Jing et al., 2022, Tables I and IV; the paper's main
# one): ResNet-50 RGB features, pseudo-LiDAR patches of frames t-1..t moved into frame t with
# the infos' poses (Eq. 6), PRT fusion (Eq. 8), front camera, vehicles, SORT tracklets of the
# ground-truth 2D boxes (predicted association). Schedule: ours
# (./_base_/schedules/adamw-20e.py).
_base_ = ['mmdet3d::_base_/default_runtime.py', './_base_/models/prt-fusion_r50.py',
          './_base_/datasets/tracklet-waymo.py', './_base_/schedules/adamw-20e.py']

num_prev_frames = 1
model = dict(head=dict(mode='prt', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
default_hooks = dict(checkpoint=dict(interval=5))
