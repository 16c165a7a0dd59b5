# IPD3D on KITTI: upstream SMOKE's KITTI config
# (`mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py`: DLA-34 + DLANeck
# with deformable convolutions, 1280 x 384, 72 epochs of Adam on 4 GPUs x 8, SMOKE's KITTI
# priors base_depth (28.01, 16.32) and (l, h, w) Pedestrian (0.88, 1.73, 0.67), Cyclist
# (1.78, 1.70, 0.58), Car (3.88, 1.63, 1.53)) with the IPD3D detector and head: IPD,
# enlarged positives and ORC; 3 classes in one group (class_groups=None; CBGS' groups are
# nuScenes'). Data as upstream, loaded by KittiMono3DDataset (KittiDataset + input checks).
#
# Phi. KITTI has one camera model, but its rectified P2 focal length differs between the
# calibration days (about 707 - 721.5 px): Phi = 721.5377 px (P2 of the 2011_09_26
# calibration, also that of the upstream sample frames) makes IPD the identity there and
# evens out the others (s <= 1.02). To use a nuScenes-trained
# IPD3D on KITTI, Phi must instead match that model's network-input virtual focal (see
# `./ipd3d_hourglass104_8xb4-24e_nus-to-kitti-mono3d.py`).
_base_ = ['mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py']
custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)

class_names = ['Pedestrian', 'Cyclist', 'Car']
model = dict(
    type='IPD3D',
    ipd_neck=dict(type='IPDNeck', virtual_focal=721.5377, center='image_center'),
    bbox_head=dict(
        type='IPD3DHead',
        class_names=class_names,
        class_groups=None,
        use_orc=True,
        orc_score=True,
        loss_orc=dict(type='ORCLoss', normalize='image', loss_weight=1.0),
        gaussian_radius_scale=2.0,  # enlarged positives (ours, as the nuScenes configs)
        min_radius=1))

train_dataloader = dict(dataset=dict(type='KittiMono3DDataset'))
val_dataloader = dict(dataset=dict(type='KittiMono3DDataset'))
test_dataloader = val_dataloader
