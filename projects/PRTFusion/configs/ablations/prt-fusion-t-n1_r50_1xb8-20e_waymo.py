# Table IV ablation (Jing et al., 2022), Waymo setting: T-fusion PL_{t-1->t}: the
# pseudo-LiDAR patches of frames t-1..t moved into frame t (Eq. 6) and fused by G_TF (Eq. 7);
# no RGB branch, so no backbone. Everything else as ../prt-fusion-n1_r50_1xb8-20e_waymo.py.
_base_ = ['../prt-fusion-n1_r50_1xb8-20e_waymo.py']

num_prev_frames = 1
model = dict(backbone=None, head=dict(mode='t', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
