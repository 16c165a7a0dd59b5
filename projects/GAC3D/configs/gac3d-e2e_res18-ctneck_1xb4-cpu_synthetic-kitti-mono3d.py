# GAC3D-E2E sized for the CPU: ./gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py with
# the guidance from the internal depth branch on the neck features instead of the rendered
# depth maps (which the pipeline still loads, unused: the same data as the other two CPU
# configs). Unsupervised, as the reference (no loss on the branch).
_base_ = ['./gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py']

model = dict(depth_guidance=dict(type='DepthGuidance', mode='e2e', in_channels=64, stride=4))
