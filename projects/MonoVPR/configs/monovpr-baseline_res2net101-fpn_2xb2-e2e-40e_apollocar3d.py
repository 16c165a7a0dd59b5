# Table 2 'Baseline' (BAAM-like heads): BAAM's bi-contextual attention for translation (8 tokens of
# the top pyramid level, no hierarchical context, no GDA) and the single-step template
# deformation for shape (M = M_s + W_V V: no concept attention, no offset branch).
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(
    hdca_head=dict(context_levels=(-1, ), context_pool=(2, 4), gda='none'),
    bimr_head=dict(num_mha_layers=0, with_offsets=False)))
