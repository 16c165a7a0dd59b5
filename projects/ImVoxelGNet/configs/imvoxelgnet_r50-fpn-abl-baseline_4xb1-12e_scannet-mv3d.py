# Table 2 "baseline": multi-view ImVoxelNet (no feature expansion, no GIP), trained with the
# same configuration as ImVoxelGNet (the paper retrains ImVoxelNet this way).
_base_ = ['mono3d_plugins::ImVoxelGNet/_base_/imvoxelgnet_scannet-mv3d.py']
