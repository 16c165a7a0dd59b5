# The PRTFusion refiner (Sec. IV-C) on the synthetic ego sequences, sized for a CPU: it reads a
# monocular detector's stored predictions (mmengine DumpResults .pkl of a tools/test.py run:
# `--cfg-options test_evaluator.type=DumpResults test_evaluator.out_file_path=preds.pkl`),
# tracks their 2D boxes with SORT, replaces each box's depth by the estimate of the CPU
# PRTDepthEstimator (./prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq.py; its trained
# checkpoint in $MONO3D_PRT_ESTIMATOR) along the box's viewing ray, and scores the refined
# boxes: 3D tracking-by-detection (KalmanBox3DTracker, ego motion from the poses) by MOTMetric.
# Run: tools/test.py <this config> <any checkpoint of this model, e.g. an empty state dict>.
# With `model.depth_estimator=None` the same pass scores the detector's own boxes.
_base_ = ['./prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq.py']

estimator = _base_.model
model = dict(
    _delete_=True, type='PRTFusion',
    predictions='{{$MONO3D_PRT_PREDICTIONS:work_dirs/synthetic_detector/preds.pkl}}',
    depth_estimator=estimator,
    depth_estimator_checkpoint='{{$MONO3D_PRT_ESTIMATOR:work_dirs/prt_cpu/epoch_20.pth}}',
    num_prev_frames=1,
    tracker=dict(type='Sort2DTracker', max_age=1, min_hits=0, iou_threshold=0.3),
    data_preprocessor=_base_.model.data_preprocessor)
test_evaluator = dict(
    _delete_=True, type='MOTMetric', similarity='iou_3d', threshold=0.25,
    tracker=dict(type='KalmanBox3DTracker', cost='iou_3d', threshold=0.01, max_age=2,
                 min_hits=3))
custom_hooks = [dict(type='PRTFusionSequenceHook')]
