# Upstream mmdet3d's DLA-34 + DLANeck as in SMOKE (GN, deformable convolutions in the neck,
# 64 output channels), to swap into a GAC3D config:
#     _base_ = ['../gac3d_..._res18...py', './_base_/dla34-dlaneck.py']
#     model = dict(backbone={{_base_.dla34_backbone}}, neck={{_base_.dla34_neck}}, ...)
dla34_backbone = dict(
    _delete_=True, type='DLANet', depth=34, in_channels=3,
    norm_cfg=dict(type='GN', num_groups=32),
    init_cfg=dict(type='Pretrained',
                  checkpoint='http://dl.yf.io/dla/models/imagenet/dla34-ba72cf86.pth'))
dla34_neck = dict(
    _delete_=True, type='DLANeck', in_channels=[16, 32, 64, 128, 256, 512], start_level=2,
    end_level=5, norm_cfg=dict(type='GN', num_groups=32))
