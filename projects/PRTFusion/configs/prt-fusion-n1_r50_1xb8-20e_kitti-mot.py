# PRT fusion, KITTI MOT setting (Jing et al., 2022, Table III): ResNet-50 RGB features
# (ImageNet), pseudo-LiDAR patches of frames t-1..t with ego-motion compensation (oxts poses),
# PRT fusion (Eq. 8), SORT tracklets of the ground-truth 2D boxes. The schedule is ours
# (./_base_/schedules/adamw-20e.py): the paper gives none.
_base_ = ['mmdet3d::_base_/default_runtime.py', './_base_/models/prt-fusion_r50.py',
          './_base_/datasets/tracklet-kitti-mot.py', './_base_/schedules/adamw-20e.py']

num_prev_frames = 1
model = dict(head=dict(mode='prt', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
default_hooks = dict(checkpoint=dict(interval=5))
