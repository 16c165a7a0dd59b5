# Table 7 'Fixed weights': M_final = M_base + O(T) (w1 = w2 = 1, not learned).
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(bimr_head=dict(learnable_fusion=False)))
