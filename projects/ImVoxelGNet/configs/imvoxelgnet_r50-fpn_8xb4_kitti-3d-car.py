# Upstream's KITTI ImVoxelNet (mmdet3d::imvoxelnet/..., OutdoorImVoxelNeck + Anchor3DHead,
# its pipelines, schedule and KittiMetric unchanged) with ImVoxelGNet's two modules on its
# 64-channel FPN map: the learnable 8-neighbour feature expansion and the GIP gate. The paper
# evaluates only on ScanNet; this is the outdoor use the issue asks for.
_base_ = ['mmdet3d::imvoxelnet/imvoxelnet_8xb4_kitti-3d-car.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

model = dict(
    type='ImVoxelGNet',
    feature_expansion=dict(type='FeatureExpansion', channels=64, mode='learnable8'),
    gip_neck=dict(type='GIPNeck', in_channels=64))
