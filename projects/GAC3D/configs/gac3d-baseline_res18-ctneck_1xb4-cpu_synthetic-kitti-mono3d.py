# The plain-convolution baseline of ./gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py:
# same data pipeline (the depth maps are loaded but unused), same seed and budget; the seven
# branches are plain 3x3 convolutions, no depth guidance, no ground guide.
_base_ = ['./gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py']

model = dict(depth_guidance=None, bbox_head=dict(use_pac=False, ground_guide=None))
