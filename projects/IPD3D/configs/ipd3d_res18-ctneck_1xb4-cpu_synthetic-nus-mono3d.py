# `./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py` + IPD only (IPD3D Sec. III-B):
# the IPDNeck between the CenterNet neck and the UNCHANGED upstream SMOKEMono3DHead,
# Phi = 1000 px, so the pair isolates IPD's effect on the unseen rear camera (no ORC,
# class groups or enlarged positives).
#
# Phi is in original-image pixels (AffineResize keeps the original `cam2img`): front
# f = 1266 -> s = 0.79 (zoom-out, pads), rear f = 809 -> s = 1.24 (zoom-in, crops). Both
# cameras are 1600 x 900 and resized by the same k = 512 / 1600, so the network's virtual
# camera is one: focal k * Phi = 320 px at its 512 x 288 input. Cameras of different image
# sizes would need Phi scaled by 1 / k each to share it (see the header of
# `./ipd3d_hourglass104_8xb4-24e_nus-mono3d.py`).
_base_ = ['./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py']

model = dict(
    type='IPD3D',
    ipd_neck=dict(type='IPDNeck', virtual_focal=1000.0, center='image_center'))
