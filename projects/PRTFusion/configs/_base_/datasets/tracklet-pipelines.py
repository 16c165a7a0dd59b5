# Pipelines of TrackletDataset samples (the contract: mono3d_plugins/prt/tracklet_dataset.py):
# image of frame t, its 2D / 3D boxes and depths, the dense depth maps of frames t-n..t
# (`depth_maps`, KITTI-style 16-bit PNGs, depth * 256) and the tracklet fields. No geometric
# augmentation (the paper uses none for the per-object depth; it would have to move the
# track boxes and the depth maps too).
backend_args = None
load_annotations = dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                        with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True)
train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    load_annotations,
    dict(type='LoadTrackletDepth', depth_scale=256.0),
    dict(type='PackTrackletInputs'),
]
test_pipeline = train_pipeline
