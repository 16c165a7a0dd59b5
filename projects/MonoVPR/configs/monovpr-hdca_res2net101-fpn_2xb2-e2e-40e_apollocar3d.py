# Table 2 '+HDCA': HDCA for translation, the baseline's single-step template deformation.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(bimr_head=dict(num_mha_layers=0, with_offsets=False)))
