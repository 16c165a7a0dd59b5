# MonoVPR's optimisation (paper, Implementation Details): AdamW, global batch 4 (2 GPUs x 2),
# learning rate 1e-4 decayed to 1e-5 for the final 10 epochs. The paper gives neither the
# number of epochs nor the weight decay: 40 epochs and 1e-4 are ours.
max_epochs = 40
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=5)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
optim_wrapper = dict(
    type='OptimWrapper',
    optimizer=dict(type='AdamW', lr=1e-4, weight_decay=1e-4),
    clip_grad=dict(max_norm=35, norm_type=2))
param_scheduler = [
    dict(type='LinearLR', start_factor=0.001, by_epoch=False, begin=0, end=500),
    dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True,
         milestones=[max_epochs - 10], gamma=0.1),
]
auto_scale_lr = dict(enable=False, base_batch_size=4)
