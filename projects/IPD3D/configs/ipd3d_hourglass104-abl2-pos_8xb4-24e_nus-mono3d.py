# IPD3D ablation (Table II), row 2: + positive sample selection, i.e. an enlarged
# Gaussian kernel on the ground-truth heatmap (Sec. IV-D I). The paper gives no size;
# ours: twice the CenterNet radius, at least 1 cell.
_base_ = ['./ipd3d_hourglass104-abl1-smoke_8xb4-24e_nus-mono3d.py']

model = dict(bbox_head=dict(gaussian_radius_scale=2.0, min_radius=1))
