# Table 2 a1: the fixed 4-neighbour kernel (centre 1/2, 4 neighbours 1/8); no GIP.
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']

model = dict(feature_expansion=dict(type='FeatureExpansion', channels=256, mode='fixed4'))
