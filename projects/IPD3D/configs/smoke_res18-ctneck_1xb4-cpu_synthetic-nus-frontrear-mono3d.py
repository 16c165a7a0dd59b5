# `./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py` trained on TWO cameras at once, the
# synthetic nuScenes FRONT (f = 1266 px) and REAR (f = 809 px) cameras of the same scenes,
# as nuScenes training mixes its six cameras (IPD3D Table III in miniature). A depth
# regressor that reads apparent size cannot fit both focal lengths with one mapping; the
# feature-level IPD pair `./ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py`
# maps both to one virtual camera. Data: as the single-camera config, generated with
# `--cameras nus_front,nus_rear`.
_base_ = ['./smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py']

data_root = '{{$MONO3D_SYNTH_ROOT:data/synthetic/}}'
front_train = dict(type='KittiMono3DDataset', data_root=data_root,
                   ann_file='nus_front_infos_train.pkl', data_prefix=dict(img='images/nus_front'),
                   pipeline={{_base_.train_pipeline}}, modality={{_base_.input_modality}},
                   metainfo={{_base_.metainfo}}, box_type_3d='Camera', test_mode=False,
                   backend_args=None)
rear_train = dict(front_train, ann_file='nus_rear_infos_train.pkl',
                  data_prefix=dict(img='images/nus_rear'))
train_dataloader = dict(dataset=dict(_delete_=True, type='ConcatDataset',
                                     datasets=[front_train, rear_train]))
