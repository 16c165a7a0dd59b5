Collections:
  - Name: Quickstart
    Metadata:
      Training Data: mono3d_plugins synthetic world (KITTI-like camera)
      Architecture:
        - SMOKE
        - ResNet-18
    README: README.md

Models:
  - Name: smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d
    In Collection: Quickstart
    Config: configs/quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py
    Metadata:
      Training Resources: 1x CPU (2 cores)
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic-kitti
        Metrics: {}
    Weights: null
  - Name: ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d
    In Collection: Quickstart
    Config: configs/quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py
    Metadata:
      Architecture:
        - IPD3D
        - ResNet-18
        - DLANeck (no DCN)
      Training Resources: 1x CPU (2 cores)
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic-kitti
        Metrics: {}
    Weights: null
  - Name: ipd3d-noipd_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d
    In Collection: Quickstart
    Config: configs/quickstart/ipd3d-noipd_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py
    Metadata:
      Architecture:
        - IPD3D (without IPD)
        - ResNet-18
        - DLANeck (no DCN)
      Training Resources: 1x CPU (2 cores)
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic-kitti
        Metrics: {}
    Weights: null
  - Name: ipd3d_res18-ctneck_1xb8-cpu_synthetic-kitti-mono3d
    In Collection: Quickstart
    Config: configs/quickstart/ipd3d_res18-ctneck_1xb8-cpu_synthetic-kitti-mono3d.py
    Metadata:
      Architecture:
        - IPD3D (CenterNet neck on the last stage)
        - ResNet-18
      Training Resources: 1x CPU (2 cores)
    Results:
      - Task: 3D Object Detection
        Dataset: synthetic-kitti
        Metrics: {}
    Weights: null
