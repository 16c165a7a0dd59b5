# `./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py` (front + rear cameras in
# training) + the feature-level IPDNeck, Phi = 1000 px (front s = 0.79, rear s = 1.24), as in
# `./ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py`: the backbone now sees both zoom
# directions in training, as in the paper's six-camera nuScenes setting.
_base_ = ['./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py']

model = dict(
    type='IPD3D',
    ipd_neck=dict(type='IPDNeck', virtual_focal=1000.0, center='image_center'))
