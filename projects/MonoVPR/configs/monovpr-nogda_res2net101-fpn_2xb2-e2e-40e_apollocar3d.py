# Table 4 'HDCA (w/o GDA)': the hierarchical context used as it is (X_F* = X_F).
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(hdca_head=dict(gda='none')))
