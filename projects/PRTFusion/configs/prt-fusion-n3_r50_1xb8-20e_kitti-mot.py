# `./prt-fusion-n1_r50_1xb8-20e_kitti-mot.py` with n = 3 previous frames (Table IV, third
# group: PRT RGB_t + PL_{t-3->t}).
_base_ = ['./prt-fusion-n1_r50_1xb8-20e_kitti-mot.py']

num_prev_frames = 3
model = dict(head=dict(num_prev_frames=num_prev_frames))
train_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
val_dataloader = dict(dataset=dict(num_prev_frames=num_prev_frames))
test_dataloader = val_dataloader
