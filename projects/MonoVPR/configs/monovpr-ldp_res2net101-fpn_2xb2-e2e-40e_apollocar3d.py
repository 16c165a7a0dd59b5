# Table 4 'HDCA+LDP': the GDA block with its local detail path only.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(hdca_head=dict(gda='ldp')))
