# IPD3D ablation (Table II), row 4: + multi-group refinement, the six CBGS class groups,
# each with its own classification / regression 1x1 convs (Sec. IV-D III);
# `class_groups` of the full model's config (mono3d_plugins.ipd3d.NUSCENES_CLASS_GROUPS).
_base_ = ['./ipd3d_hourglass104-abl3-ipd_8xb4-24e_nus-mono3d.py']

model = dict(bbox_head=dict(class_groups={{_base_.class_groups}}))
