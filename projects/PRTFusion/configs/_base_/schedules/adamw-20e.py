# Our schedule for the per-object depth model (the paper gives none): the model base's AdamW
# (lr 2e-4, weight decay 1e-4, gradients clipped at 10), 20 epochs, x0.1 at epoch 16,
# validation every 5 epochs (the configs checkpoint every 5 too).
max_epochs = 20
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=5)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
param_scheduler = [dict(type='MultiStepLR', begin=0, end=max_epochs, by_epoch=True,
                        milestones=[16], gamma=0.1)]
