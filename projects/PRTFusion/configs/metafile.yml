# Paths are relative to the installed package's mono3d_plugins/.mim folder (as the
# Import lines of model-index.yml), where configs/PRTFusion links to projects/PRTFusion/configs.
# No results are listed: nothing here has been trained on the real datasets. The paper's numbers
# (Jing et al., 2022) are quoted, labelled as the paper's, in projects/PRTFusion/README.md.
Collections:
  - Name: PRTFusion
    Metadata:
      Training Data:
        - Waymo Open Dataset
        - KITTI
      Architecture:
        - ResNet-50
        - PatchNet-style pseudo-LiDAR encoder
        - PR fusion
        - T fusion
        - SORT
    Paper:
      Title: 'Depth Estimation Matters Most: Improving Per-Object Depth Estimation for Monocular
        3D Detection and Tracking'
      URL: https://arxiv.org/abs/2206.03666
    README: projects/PRTFusion/README.md

Models:
  # the paper's Waymo setting (Tables I, IV), n = 1 and n = 3
  - Name: prt-fusion-n1_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-n1_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  - Name: prt-fusion-n3_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-n3_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  # the paper's KITTI MOT setting (Table III), n = 1 and n = 3
  - Name: prt-fusion-n1_r50_1xb8-20e_kitti-mot
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-n1_r50_1xb8-20e_kitti-mot.py
    Metadata:
      Training Data: KITTI tracking
    Results:
      - Task: Per-object Depth Estimation
        Dataset: KITTI tracking
        Metrics: {}
    Weights: null
  - Name: prt-fusion-n3_r50_1xb8-20e_kitti-mot
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-n3_r50_1xb8-20e_kitti-mot.py
    Metadata:
      Training Data: KITTI tracking
    Results:
      - Task: Per-object Depth Estimation
        Dataset: KITTI tracking
        Metrics: {}
    Weights: null
  # the paper's KITTI detection setting (Table II, PR fusion)
  - Name: prt-fusion-pr_r50_1xb8-20e_kitti-det
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-pr_r50_1xb8-20e_kitti-det.py
    Metadata:
      Training Data: KITTI
    Results:
      - Task: Per-object Depth Estimation
        Dataset: KITTI
        Metrics: {}
    Weights: null
  # CPU-sized synthetic configs: the depth model and the refiner over a detector's predictions
  - Name: prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq.py
    Metadata:
      Training Data: synthetic ego sequences
    Results:
      - Task: Per-object Depth Estimation
        Dataset: synthetic ego sequences
        Metrics: {}
    Weights: null
  - Name: prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq
    In Collection: PRTFusion
    Config: configs/PRTFusion/prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq.py
    Metadata:
      Training Data: synthetic ego sequences
    Results:
      - Task: Multi-object Tracking
        Dataset: synthetic ego sequences
        Metrics: {}
    Weights: null
