# ImVoxelGNet as the paper reports it (Table 1, Table 2 "a3 + b"): the learnable
# 8-neighbour feature expansion (initialised from the fixed 8-neighbour kernel, one kernel
# per channel) before back-projection and the GIP occupancy gate (three 3D conv modules ->
# one channel -> sigmoid -> multiply) before the 3D neck, unsupervised as in the paper, in
# ImVoxelNet's multi-view ScanNet setting (./_base_/imvoxelgnet_scannet-mv3d.py).
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

model = dict(
    feature_expansion=dict(type='FeatureExpansion', channels=256, mode='learnable8',
                           init='fixed8'),
    gip_neck=dict(type='GIPNeck', in_channels=256))
