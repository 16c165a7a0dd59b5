# Table IV ablation (Jing et al., 2022), Waymo setting: PL_t, the pseudo-LiDAR-only
# (PatchNet-style) baseline: the current frame's patch (Eq. 3-4) alone; no RGB branch, so no
# backbone. Everything else as ../prt-fusion-n1_r50_1xb8-20e_waymo.py.
_base_ = ['../prt-fusion-n1_r50_1xb8-20e_waymo.py']

num_prev_frames = 0
model = dict(backbone=None, head=dict(mode='pl', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
