# Paths are relative to the installed package's mono3d_plugins/.mim folder (as the
# Import lines of model-index.yml), where configs/ImVoxelGNet links to
# projects/ImVoxelGNet/configs. No results are listed: nothing here was trained at the
# paper's scale; the synthetic evidence is in benchmarks/results/imvoxelgnet_ablation.md.
Collections:
  - Name: ImVoxelGNet
    Metadata:
      Training Data: ScanNet
      Architecture:
        - ImVoxelNet
        - FeatureExpansion
        - GIPNeck
    Paper:
      Title: 'ImVoxelGNet: Image to voxels geometry-aware projection for multi-view RGB-based 3D object detection'
      URL: https://doi.org/10.1371/journal.pone.0320589
    README: projects/ImVoxelGNet/README.md

Models:
  - Name: imvoxelgnet_r50-fpn_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (learnable8)
        - GIPNeck
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # the paper's ScanNet multi-view setting, Table 2 row a3 + b; the paper reports mAP@0.25 +2.1 over its ImVoxelNet baseline (paper's number, not measured here)
  - Name: imvoxelgnet_r50-fpn-abl-baseline_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn-abl-baseline_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # Table 2 baseline (multi-view ImVoxelNet)
  - Name: imvoxelgnet_r50-fpn-abl-a1-fixed4_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn-abl-a1-fixed4_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (fixed4)
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # Table 2 a1
  - Name: imvoxelgnet_r50-fpn-abl-a2-fixed8_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn-abl-a2-fixed8_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (fixed8)
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # Table 2 a2
  - Name: imvoxelgnet_r50-fpn-abl-a3-learnable8_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn-abl-a3-learnable8_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (learnable8)
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # Table 2 a3
  - Name: imvoxelgnet_r50-fpn-abl-b-gip_4xb1-12e_scannet-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn-abl-b-gip_4xb1-12e_scannet-mv3d.py
    Metadata:
      Training Data: ScanNet
      Training Resources: 4x GPU
      Architecture:
        - ResNet-50
        - FPN
        - GIPNeck
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: ScanNet
        Metrics: {}
    Weights: null
    # Table 2 b
  - Name: imvoxelgnet_r50-fpn_2xb4_sunrgbd-3d-10class
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn_2xb4_sunrgbd-3d-10class.py
    Metadata:
      Training Data: SUN RGB-D
      Training Resources: 2x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (learnable8)
        - GIPNeck
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: SUN RGB-D
        Metrics: {}
    Weights: null
    # upstream's monocular SUN RGB-D ImVoxelNet with the two modules
  - Name: imvoxelgnet_r50-fpn_8xb4_kitti-3d-car
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r50-fpn_8xb4_kitti-3d-car.py
    Metadata:
      Training Data: KITTI
      Training Resources: 8x GPU
      Architecture:
        - ResNet-50
        - FPN
        - FeatureExpansion (learnable8)
        - GIPNeck
        - Anchor3DHead
    Results:
      - Task: 3D Object Detection
        Dataset: KITTI
        Metrics: {}
    Weights: null
    # upstream's KITTI ImVoxelNet with the two modules
  - Name: imvoxelgnet_r18-tiny_1xb2-cpu_synthetic-rooms-mv3d
    In Collection: ImVoxelGNet
    Config: configs/ImVoxelGNet/imvoxelgnet_r18-tiny_1xb2-cpu_synthetic-rooms-mv3d.py
    Metadata:
      Training Data: synthetic rooms
      Training Resources: CPU
      Architecture:
        - ResNet-18 (16 base channels)
        - FPN
        - FeatureExpansion (learnable8)
        - GIPNeck
        - ImVoxelHead
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic rooms
        Metrics: {}
    Weights: null
    # CPU-sized, on mono3d-synth-rooms
