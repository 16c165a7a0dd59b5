# GAC3D without the geometric ground guide (thesis Table 7.7 ablation): depth-adaptive
# branches guided by the external depth map; centres from the keypoint least squares alone.
# Same training as ./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py (the guide only acts at
# inference: a checkpoint of either config tests with both).
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py']

model = dict(bbox_head=dict(ground_guide=None))
