# IPD3D ablation (Table II), row 5: + ORC loss (Sec. III-C, eq. 4-5; scores fused with the
# ORC confidence at inference, Table V "w/ ORC (infer)"). This row's model is the full
# `./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py`.
_base_ = ['./ipd3d_hourglass104-abl4-mg_8xb4-24e_nus-mono3d.py']

model = dict(bbox_head=dict(use_orc=True))
