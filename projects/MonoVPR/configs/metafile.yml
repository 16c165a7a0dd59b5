# Paths are relative to the installed package's mono3d_plugins/.mim folder (as the
# Import lines of model-index.yml), where configs/MonoVPR links to projects/MonoVPR/configs.
Collections:
  - Name: MonoVPR
    Metadata:
      Training Data: ApolloCar3D
      Architecture:
        - Mask R-CNN
        - HDCAHead
        - BIMRHead
    Paper:
      Title: 'Monocular Vehicle Pose and Shape Reconstruction via Dynamic Context Adaptation and Progressive Geometry Refinement'
    README: projects/MonoVPR/README.md

Models:
  - Name: monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # the paper's setting, stage 2 (end-to-end); paper Table 1 (its numbers, not measured here): A3DP-Abs mean 25.60 / c-l 48.66 / c-s 24.42, A3DP-Rel 23.26 / 46.66 / 20.73
  - Name: monovpr-2d_res2net101-fpn_2xb2-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-2d_res2net101-fpn_2xb2-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # stage 1 of the two-stage schedule: the 2D detector only
  - Name: monovpr_r50-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr_r50-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - ResNet-50
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # ResNet-50 backbone instead of Res2Net-101
  - Name: monovpr-baseline_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-baseline_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 2 'Baseline' (BAAM-like heads)
  - Name: monovpr-hdca_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-hdca_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 2 '+HDCA'
  - Name: monovpr-bimr_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-bimr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 2 '+BIMR'
  - Name: monovpr-bimr-t1_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-bimr-t1_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 3, BIMR T = 1
  - Name: monovpr-bimr-t2_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-bimr-t2_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 3, BIMR T = 2
  - Name: monovpr-bimr-t4_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-bimr-t4_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 3, BIMR T = 4
  - Name: monovpr-nogda_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-nogda_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 4 'HDCA (w/o GDA)'
  - Name: monovpr-ldp_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-ldp_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 4 'HDCA+LDP'
  - Name: monovpr-ggp_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-ggp_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 4 'HDCA+GGP'
  - Name: monovpr-fixedw_res2net101-fpn_2xb2-e2e-40e_apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr-fixedw_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py
    Metadata:
      Training Data: ApolloCar3D
      Training Resources: 2x GPU
      Architecture:
        - Res2Net-101
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: ApolloCar3D
        Metrics: {}
    Weights: null
    # Table 7 'Fixed weights'
  - Name: monovpr_r18-fpn_1xb2-cpu_synthetic-apollocar3d
    In Collection: MonoVPR
    Config: configs/MonoVPR/monovpr_r18-fpn_1xb2-cpu_synthetic-apollocar3d.py
    Metadata:
      Training Data: synthetic mesh world (ApolloCar3D layout)
      Training Resources: CPU
      Architecture:
        - ResNet-18
        - FPN
        - MonoVPRRoIHead
    Results:
      - Task: Monocular 3D Vehicle Pose and Shape
        Dataset: synthetic mesh world
        Metrics: {}
    Weights: null
    # CPU-sized: the tests' tools/train.py + tools/test.py run and benchmarks/monovpr_synthetic_probe.py
