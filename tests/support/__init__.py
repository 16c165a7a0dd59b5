"""What several test modules share, so that no test module imports another one.

- :mod:`.cameras`: the KITTI ``P2`` matrices of the two real sample frames.
- :mod:`.upstream_samples`: the real KITTI / nuScenes samples of mmdet3d's test data made
  loadable (v2 infos written into a temporary folder) and the upstream loading steps.
- :mod:`.kitti_scene`: a deterministic KITTI-like scene with its KITTI annotations.
- :mod:`.tool_runs`: configs inheriting the shipped ones, run through mmdet3d's tools.
- :mod:`.toy`: a tiny mmengine model / dataset / metric / hook for the compat tests.
- :mod:`.ipd3d_models`: test backbones and heads of the IPD3D detector tests.
"""
