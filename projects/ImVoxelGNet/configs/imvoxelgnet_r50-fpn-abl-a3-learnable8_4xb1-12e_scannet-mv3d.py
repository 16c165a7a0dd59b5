# Table 2 a3: the learnable 8-neighbour kernel (initialised from fixed8); no GIP.
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

model = dict(feature_expansion=dict(type='FeatureExpansion', channels=256, mode='learnable8'))
