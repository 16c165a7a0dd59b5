# MonoVPR with mmdet's ResNet-50 + FPN instead of Res2Net-101 (a lighter backbone); otherwise
# ./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(
    backbone=dict(
        _delete_=True, type='mmdet.ResNet', depth=50, num_stages=4, out_indices=(0, 1, 2, 3),
        frozen_stages=1, norm_cfg=dict(type='BN', requires_grad=True), norm_eval=True,
        style='pytorch', init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet50')))
load_from = None
