Import:
  - configs/quickstart/metafile.yml
