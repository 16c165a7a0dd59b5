# The DLA-34 baseline: plain 3x3 branches, no depth guidance, no ground guide.
_base_ = ['./gac3d-baseline_res18-ctneck_1xb8-70e_kitti-mono3d.py', './_base_/dla34-dlaneck.py']

model = dict(
    backbone={{_base_.dla34_backbone}},
    neck={{_base_.dla34_neck}},
    bbox_head=dict(in_channels=64, transfer_channels=None, feat_channels=256))
