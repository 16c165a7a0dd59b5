# Upstream's monocular SUN RGB-D ImVoxelNet (mmdet3d::imvoxelnet/..., one view per sample,
# its pipelines, schedule and IndoorMetric unchanged) with ImVoxelGNet's two modules: the
# learnable 8-neighbour feature expansion on the 256-channel FPN map and the GIP gate.
# With `feature_expansion=None, gip_neck=None, mask_behind_camera=False` this is upstream
# ImVoxelNet exactly (the detector's identity anchor).
_base_ = ['mmdet3d::imvoxelnet/imvoxelnet_2xb4_sunrgbd-3d-10class.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

model = dict(
    type='ImVoxelGNet',
    feature_expansion=dict(type='FeatureExpansion', channels=256, mode='learnable8'),
    gip_neck=dict(type='GIPNeck', in_channels=256))
