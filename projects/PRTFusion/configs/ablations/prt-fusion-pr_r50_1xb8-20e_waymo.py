# Table IV ablation (Jing et al., 2022), Waymo setting: RGB_t + PL_t, PR fusion (Eq. 5) of the
# current frame only. Everything else as ../prt-fusion-n1_r50_1xb8-20e_waymo.py.
_base_ = ['../prt-fusion-n1_r50_1xb8-20e_waymo.py']

num_prev_frames = 0
model = dict(head=dict(mode='pr', num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
