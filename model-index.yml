Import:
  - configs/quickstart/metafile.yml
  - projects/IPD3D/configs/metafile.yml
