# IPD3D on nuScenes with SMOKE's backbone: DLA-34 + DLANeck (GroupNorm, deformable
# convolutions kept: a GPU setting) as in upstream
# `mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py`, ImageNet DLA-34
# weights; everything else (IPD, head, data, schedule) is the paper's nuScenes setting of
# `./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py`, read its header for Phi, the input size
# and the priors. The 896 x 512 input is a multiple of DLA's stride 32.
_base_ = ['./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py']

model = dict(
    data_preprocessor=dict(pad_size_divisor=32),
    backbone=dict(
        _delete_=True,
        type='DLANet',
        depth=34,
        in_channels=3,
        norm_cfg=dict(type='GN', num_groups=32),
        init_cfg=dict(
            type='Pretrained',
            checkpoint='http://dl.yf.io/dla/models/imagenet/dla34-ba72cf86.pth')),
    neck=dict(
        _delete_=True,
        type='DLANeck',
        in_channels=[16, 32, 64, 128, 256, 512],
        start_level=2,
        end_level=5,
        norm_cfg=dict(type='GN', num_groups=32),
        use_dcn=True),
    bbox_head=dict(in_channels=64, feat_channels=64))

find_unused_parameters = True  # as upstream SMOKE with DLA-34
