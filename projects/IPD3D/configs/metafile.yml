# Paths are relative to the installed package's mono3d_plugins/.mim folder (as the
# Import lines of model-index.yml), where configs/IPD3D links to projects/IPD3D/configs.
Collections:
  - Name: IPD3D
    Metadata:
      Training Data: nuScenes
      Architecture:
        - IPD3D
        - SMOKE
    Paper:
      Title: 'IPD3D: Camera-Agnostic Lightweight Monocular 3D Detection via Geometric Decoupling'
    README: projects/IPD3D/README.md

Models:
  - Name: ipd3d_hourglass104_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - IPD
        - ORC
        - multi-group
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # the paper's nuScenes setting (Tables I-III)
  - Name: ipd3d_dla34_dlaneck_gn-all_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_dla34_dlaneck_gn-all_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - DLA-34
        - IPD
        - ORC
        - multi-group
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # SMOKE's DLA-34 backbone, otherwise the paper's nuScenes setting
  - Name: ipd3d_hourglass104-abl1-smoke_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104-abl1-smoke_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - SMOKE
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # Table II row 1: SMOKE baseline
  - Name: ipd3d_hourglass104-abl2-pos_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104-abl2-pos_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - SMOKE
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # Table II row 2: + positive sample selection
  - Name: ipd3d_hourglass104-abl3-ipd_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104-abl3-ipd_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - IPD
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # Table II row 3: + IPD module
  - Name: ipd3d_hourglass104-abl4-mg_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104-abl4-mg_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - IPD
        - multi-group
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # Table II row 4: + multi-group refinement
  - Name: ipd3d_hourglass104-abl5-orc_8xb4-24e_nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104-abl5-orc_8xb4-24e_nus-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - IPD
        - ORC
        - multi-group
    Results:
      - Task: 3D Object Detection
        Dataset: nuScenes
        Metrics: {}
    Weights: null
    # Table II row 5: + ORC loss (the full model)
  - Name: ipd3d_hourglass104_8xb4-24e_nus-to-kitti-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_hourglass104_8xb4-24e_nus-to-kitti-mono3d.py
    Metadata:
      Training Data: nuScenes
      Training Resources: 8x V100
      Architecture:
        - HourglassNet-104
        - IPD
        - ORC
        - multi-group
    Results:
      - Task: 3D Object Detection
        Dataset: KITTI
        Metrics: {}
    Weights: null
    # Table IV: zero-shot test of the nuScenes model on KITTI val
  - Name: ipd3d_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py
    Metadata:
      Training Data: KITTI
      Training Resources: 4x GPU
      Architecture:
        - DLA-34
        - IPD
        - ORC
    Results:
      - Task: 3D Object Detection
        Dataset: KITTI
        Metrics: {}
    Weights: null
    # IPD3D on KITTI with upstream SMOKE's setting
  - Name: smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py
    Metadata:
      Training Data: synthetic nuScenes front camera
      Training Resources: 1x CPU (2 cores)
      Architecture:
        - ResNet-18
        - SMOKE
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic
        Metrics: {}
    Weights: null
    # CPU baseline of the cross-camera experiment
  - Name: ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py
    Metadata:
      Training Data: synthetic nuScenes front camera
      Training Resources: 1x CPU (2 cores)
      Architecture:
        - ResNet-18
        - IPD
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic
        Metrics: {}
    Weights: null
    # CPU baseline + IPD only
  - Name: smoke-vcam_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/smoke-vcam_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py
    Metadata:
      Training Data: synthetic nuScenes front camera
      Training Resources: 1x CPU (2 cores)
      Architecture:
        - ResNet-18
        - SMOKE
        - IPD (image level)
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic
        Metrics: {}
    Weights: null
    # CPU baseline + image-level IPD (VirtualCameraTransform)
  - Name: smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py
    Metadata:
      Training Data: synthetic nuScenes front + rear cameras
      Training Resources: 1x CPU (2 cores)
      Architecture:
        - ResNet-18
        - SMOKE
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic
        Metrics: {}
    Weights: null
    # CPU baseline trained on two cameras of different focal lengths
  - Name: ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d
    In Collection: IPD3D
    Config: configs/IPD3D/ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py
    Metadata:
      Training Data: synthetic nuScenes front + rear cameras
      Training Resources: 1x CPU (2 cores)
      Architecture:
        - ResNet-18
        - IPD
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic
        Metrics: {}
    Weights: null
    # the two-camera baseline + the feature-level IPDNeck
