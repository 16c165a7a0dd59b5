# PRT fusion's per-object depth model (Jing et al., 2022, Fig. 3 and Sec. III-D): F_RGB =
# ResNet-50 C5 (the paper's CenterNet backbone; ImageNet weights), RGB RoI features by
# RoIAlign 7 x 7 (Eq. 1), pseudo-LiDAR patches 32 x 32 x 3 encoded PatchNet-style (Eq. 3-4),
# T-fusion over n = num_prev_frames previous frames with ego-motion compensation (Eq. 6-7) and
# PRT fusion (Eq. 8). The dense depth is read from the samples (`depth_maps`, e.g. a depth
# network's outputs saved as KITTI-style 16-bit PNGs); set
# model.depth_source.depth_net to run a network instead.
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

num_prev_frames = 1
model = dict(
    type='PRTDepthEstimator',
    data_preprocessor=dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                           std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32),
    backbone=dict(type='mmdet.ResNet', depth=50, num_stages=4, out_indices=(3, ),
                  frozen_stages=1, norm_cfg=dict(type='BN', requires_grad=True), norm_eval=True,
                  style='pytorch',
                  init_cfg=dict(type='Pretrained', checkpoint='torchvision://resnet50')),
    depth_source=dict(type='DenseDepthSource'),
    head=dict(
        type='PRTFusionHead', mode='prt', num_prev_frames=num_prev_frames,
        pl_encoder=dict(type='PseudoLidarPatchEncoder', grid_size=(32, 32),
                        channels=(64, 128, 256), foreground_margin=0.5),
        roi_extractor=dict(type='mmdet.SingleRoIExtractor',
                           roi_layer=dict(type='RoIAlign', output_size=7, sampling_ratio=2,
                                          aligned=True),
                           out_channels=2048, featmap_strides=[32]),
        rgb_channels=256, temporal_channels=256, fused_channels=256,
        temporal_pool='attention', depth_prior=(28.01, 16.32),
        loss_depth=dict(type='UncertainL1Loss', alpha=1.0, loss_weight=1.0)))

optim_wrapper = dict(type='OptimWrapper', optimizer=dict(type='AdamW', lr=2e-4,
                                                         weight_decay=1e-4),
                     clip_grad=dict(max_norm=10.0, norm_type=2))
