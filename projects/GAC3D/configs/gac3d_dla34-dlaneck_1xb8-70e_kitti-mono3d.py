# GAC3D with DLA-34 (thesis Table 11.2): upstream mmdet3d's DLANet + DLANeck (GN, deformable
# convolutions, 64 output channels, as upstream SMOKE), seven PAC branches 64 -> 256 -> 1x1
# (CenterNet's DLA head width), external-depth guidance and the ground guide; everything
# else as ./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py.
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py', './_base_/dla34-dlaneck.py']

model = dict(
    backbone={{_base_.dla34_backbone}},
    neck={{_base_.dla34_neck}},
    bbox_head=dict(in_channels=64, transfer_channels=None, feat_channels=256))
