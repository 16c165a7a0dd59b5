# Table 2 a2: the fixed 8-neighbour kernel (centre 1/2, 8 neighbours 1/16); no GIP.
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

model = dict(feature_expansion=dict(type='FeatureExpansion', channels=256, mode='fixed8'))
