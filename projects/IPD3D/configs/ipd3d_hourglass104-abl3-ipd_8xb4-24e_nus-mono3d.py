# IPD3D ablation (Table II), row 3: + IPD module: features resampled into the virtual
# camera of focal Phi = 1000 (original-image pixels) before the head (Sec. III-B).
_base_ = ['./ipd3d_hourglass104-abl2-pos_8xb4-24e_nus-mono3d.py']

model = dict(
    ipd_neck=dict(_delete_=True, type='IPDNeck', virtual_focal=1000.0, center='image_center'))
