# The quickstart's ablation (`mono3d-quickstart --model no-ipd`): the network, head (ORC,
# enlarged positives), data and schedule of
# `./ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py` without IPD: no
# VirtualCameraTransform, so an unseen camera's objects reach the network at that camera's
# apparent size and the depth it learnt from size is off by about f_unseen / f_train.
_base_ = ['./ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py']

train_pipeline = [{{_base_.load_image}}, {{_base_.load_annotations}}, {{_base_.flip}},
                  {{_base_.resize}}, {{_base_.pack_train}}]
test_pipeline = [{{_base_.load_image}}, {{_base_.resize}}, {{_base_.pack_test}}]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
