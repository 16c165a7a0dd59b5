Import:
  - configs/quickstart/metafile.yml
  - configs/IPD3D/metafile.yml
  - configs/GAC3D/metafile.yml
  - configs/PRTFusion/metafile.yml
  - configs/PRTFusion/ablations/metafile.yml
