# Table 3: BIMR with T = 2 iterations (the main config has the paper's best, T = 3).
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(bimr_head=dict(num_iters=2)))
