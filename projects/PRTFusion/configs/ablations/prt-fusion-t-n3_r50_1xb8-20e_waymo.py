# Table IV ablation (Jing et al., 2022), Waymo setting: T-fusion PL_{t-3->t}
# (./prt-fusion-t-n1_r50_1xb8-20e_waymo.py with n = 3 previous frames).
_base_ = ['./prt-fusion-t-n1_r50_1xb8-20e_waymo.py']

num_prev_frames = 3
model = dict(head=dict(num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
