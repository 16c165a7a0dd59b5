# Table 4 'HDCA+GGP' (the table's 'GCP'): the GDA block with its global gated path only.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(hdca_head=dict(gda='ggp')))
