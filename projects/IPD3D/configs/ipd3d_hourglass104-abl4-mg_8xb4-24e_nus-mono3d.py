# IPD3D ablation (Table II), row 4: + multi-group refinement, the six CBGS class groups,
# each with its own classification / regression 1x1 convs (Sec. IV-D III).
_base_ = ['./ipd3d_hourglass104-abl3-ipd_8xb4-24e_nus-mono3d.py']

model = dict(
    bbox_head=dict(class_groups=[['car'], ['truck', 'construction_vehicle'],
                                 ['bus', 'trailer'], ['barrier'], ['motorcycle', 'bicycle'],
                                 ['pedestrian', 'traffic_cone']]))
