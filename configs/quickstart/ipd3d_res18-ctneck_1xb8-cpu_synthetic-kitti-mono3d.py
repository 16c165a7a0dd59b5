# The quickstart's neck ablation (`mono3d-quickstart --model ctneck`): the quickstart's IPD3D
# (`./ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py`: IPD, head, data, schedule) with
# mmdet's CenterNet deconvolution neck (128-64-64, no DCN) on the backbone's last stage alone,
# as `../_base_/models/smoke_res18-ctneck.py`, instead of the DLA neck over all four stages. At
# the 320 x 96 input that last stage is a 10 x 3 map, and nothing of the earlier stages reaches
# the head (benchmarks/results/quickstart_neck.md).
_base_ = ['./ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py']

model = dict(
    backbone=dict(out_indices=(3, )),
    neck=dict(_delete_=True, type='mmdet.CTResNetNeck', in_channels=256,
              num_deconv_filters=(128, 64, 64), num_deconv_kernels=(4, 4, 4), use_dcn=False),
    bbox_head=dict(in_channels=64, feat_channels=64))
