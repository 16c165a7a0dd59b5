# Upstream SMOKE (`mmdet3d::_base_/models/smoke.py`: SMOKEMono3D + SMOKEMono3DHead +
# SMOKECoder with its KITTI priors, 3 classes) sized for a CPU: a ResNet-18 backbone (no
# ImageNet weights offline) with mmdet's CenterNet deconvolution neck (128-64-64, no DCN:
# mmcv's CPU DCN is very slow) at output stride 4, and the head's branches narrowed to the
# neck's 64 channels. A model-only base: combine it with a dataset and a runtime base
#     _base_ = ['mono3d_plugins::_base_/models/smoke_res18-ctneck.py',
#               'mmdet3d::_base_/default_runtime.py']
_base_ = ['mmdet3d::_base_/models/smoke.py']

model = dict(
    backbone=dict(
        _delete_=True,
        type='mmdet.ResNet',
        depth=18,
        num_stages=4,
        out_indices=(3, ),
        norm_cfg=dict(type='BN', requires_grad=True),
        norm_eval=False,
        style='pytorch',
        init_cfg=None),
    neck=dict(
        _delete_=True,
        type='mmdet.CTResNetNeck',
        in_channels=512,
        num_deconv_filters=(128, 64, 64),
        num_deconv_kernels=(4, 4, 4),
        use_dcn=False),
    bbox_head=dict(in_channels=64, feat_channels=64, cls_branch=(128, ),
                   reg_branch=((128, ), )))
