# Table IV ablation (Jing et al., 2022), Waymo setting: RGB_t, the RGB-only baseline: the
# ResNet-50 RoI feature of the current box alone (Eq. 1) regresses the depth; no pseudo-LiDAR,
# no tracklet. Everything else as ../prt-fusion-n1_r50_1xb8-20e_waymo.py.
_base_ = ['../prt-fusion-n1_r50_1xb8-20e_waymo.py']

num_prev_frames = 0
model = dict(head=dict(mode='rgb', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
