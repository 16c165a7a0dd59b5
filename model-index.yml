Import:
  - configs/quickstart/metafile.yml
  - configs/IPD3D/metafile.yml
  - configs/GAC3D/metafile.yml
  - configs/ImVoxelGNet/metafile.yml
