# Synthetic ego sequences (mono3d_plugins.synthetic.ego_sequences: moving ego and moving objects,
# poses, rendered depth; 320 x 97 images), Car only, ground-truth 2D boxes and track ids. The
# rendered (exact) depth becomes an estimate through AddDepthNoise (`depth_noise`: 10 % smooth
# log-depth error per frame, independent across frames, 2 % per pixel), the noise knob of the
# synthetic evidence. Generate with
#     python -c "from mono3d_plugins.synthetic.ego_sequences import generate_sequences; \
#                generate_sequences('data/prt_synthetic')"
# or point MONO3D_PRT_SYNTH_ROOT at an existing output folder.
_base_ = ['./tracklet-pipelines.py']

dataset_type = 'TrackletDataset'
data_root = '{{$MONO3D_PRT_SYNTH_ROOT:data/prt_synthetic/}}'
class_names = ['Car']
depth_noise = dict(type='AddDepthNoise', relative_std=0.1, pixel_std=0.02, correlation_px=16,
                   seed=0)
synthetic_pipeline = [*_base_.train_pipeline[:3], depth_noise, _base_.train_pipeline[3]]
dataset = dict(type=dataset_type, data_root=data_root, data_prefix=dict(img='training'),
               num_prev_frames=1, association='gt',
               metainfo=dict(classes=class_names), pipeline=synthetic_pipeline)
train_dataloader = dict(
    batch_size=4, num_workers=0, persistent_workers=False,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(**dataset, ann_file='tracklet_infos_train.pkl'))
val_dataloader = dict(
    batch_size=4, num_workers=0, persistent_workers=False, drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(**dataset, ann_file='tracklet_infos_val.pkl', test_mode=True))
test_dataloader = val_dataloader
val_evaluator = dict(type='ObjectDepthMetric', gt_depth='box_center', depth_range=(0.0, 80.0))
test_evaluator = val_evaluator
