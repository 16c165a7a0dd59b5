# The Table IV ablation ladder (Jing et al., 2022) in the Waymo setting; the PRT rows are
# ../metafile.yml's prt-fusion-n{1,3}_r50_1xb8-20e_waymo. Paths are relative to the installed
# package's mono3d_plugins/.mim folder. No results: nothing here has been trained on Waymo.
Models:
  # Table IV row RGB_t
  - Name: prt-fusion-rgb_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/ablations/prt-fusion-rgb_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  # Table IV row PL_t
  - Name: prt-fusion-pl_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/ablations/prt-fusion-pl_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  # Table IV row RGB_t + PL_t
  - Name: prt-fusion-pr_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/ablations/prt-fusion-pr_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  # Table IV row T-Fusion PL_{t-1->t}
  - Name: prt-fusion-t-n1_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/ablations/prt-fusion-t-n1_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
  # Table IV row T-Fusion PL_{t-3->t}
  - Name: prt-fusion-t-n3_r50_1xb8-20e_waymo
    In Collection: PRTFusion
    Config: configs/PRTFusion/ablations/prt-fusion-t-n3_r50_1xb8-20e_waymo.py
    Metadata:
      Training Data: Waymo Open Dataset
    Results:
      - Task: Per-object Depth Estimation
        Dataset: Waymo Open Dataset
        Metrics: {}
    Weights: null
