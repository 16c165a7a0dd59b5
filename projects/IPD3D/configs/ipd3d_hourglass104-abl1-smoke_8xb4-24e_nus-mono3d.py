# IPD3D ablation (Table II), row 1: "SMOKE (baseline)". The paper's nuScenes setting
# (`./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py`: backbone, data, schedule, priors) with
# every IPD3D component off: no IPD (`ipd_neck=None`, IPD3D is then upstream SMOKEMono3D),
# one class group, no ORC, upstream's CenterNet heatmap radius. IPD3DHead with these
# options has upstream SMOKEMono3DHead's modules, losses and decoding.
# Rows 2-5 each inherit the previous row and switch one component on:
#   abl2-pos: + positive sample selection, abl3-ipd: + IPD module,
#   abl4-mg: + multi-group refinement, abl5-orc: + ORC loss (= the full model).
_base_ = ['./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py']

model = dict(
    ipd_neck=None,
    bbox_head=dict(class_groups=None, use_orc=False, gaussian_radius_scale=1.0, min_radius=0))
