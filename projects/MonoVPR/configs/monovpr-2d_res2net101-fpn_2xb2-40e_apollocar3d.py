# Stage 1 of MonoVPR's two-stage schedule (paper, Implementation Details): the 2D detector
# (RPN, boxes, masks) alone, the 3D losses off. The paper starts stage 2 from BAAM's
# pre-trained 2D model instead; this config is the way to make one.
_base_ = ['./monovpr_res2net101-fpn_2xb2-e2e-40e_apollocar3d.py']

model = dict(roi_head=dict(with_3d_loss=False))
load_from = None
