# Table 2 b: the GIP occupancy gate alone (no feature expansion).
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

model = dict(gip_neck=dict(type='GIPNeck', in_channels=256))
