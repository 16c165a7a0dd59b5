# The GAC3D baseline (thesis Table 7.6, first row): the same network with plain 3x3
# convolutions in the seven branches, no depth guidance, no ground guide.
_base_ = ['./gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py']

model = dict(depth_guidance=None, bbox_head=dict(use_pac=False, ground_guide=None))

# the GAC3D pipelines without the depth map: upstream SMOKE's KITTI pipelines
train_pipeline = [
    dict(step, type=dict(RandomFlip3DWithDepth='RandomFlip3D',
                         AffineResizeWithDepth='AffineResize',
                         PackGAC3DInputs='Pack3DDetInputs').get(step.type, step.type))
    for step in _base_.train_pipeline if step.type != 'LoadDepthMap'
]
test_pipeline = [
    dict(step, type=dict(AffineResizeWithDepth='AffineResize',
                         PackGAC3DInputs='Pack3DDetInputs').get(step.type, step.type))
    for step in _base_.test_pipeline if step.type != 'LoadDepthMap'
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
