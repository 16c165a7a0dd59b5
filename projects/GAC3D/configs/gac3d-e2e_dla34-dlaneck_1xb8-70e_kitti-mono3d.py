# GAC3D-E2E with DLA-34: the LiDAR-supervised internal depth branch on DLANeck's 64 channels.
_base_ = ['./gac3d-e2e_res18-ctneck_1xb8-70e_kitti-mono3d.py', './_base_/dla34-dlaneck.py']

model = dict(
    backbone={{_base_.dla34_backbone}},
    neck={{_base_.dla34_neck}},
    depth_guidance=dict(in_channels=64),
    bbox_head=dict(in_channels=64, transfer_channels=None, feat_channels=256))
