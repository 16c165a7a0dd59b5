# Table 2 '+BIMR': BIMR for shape, the baseline's bi-contextual attention for translation.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(
    hdca_head=dict(context_levels=(-1, ), context_pool=(2, 4), gda='none')))
