"""The KITTI ``P2`` (CAM2 projection, translation column included) of the two real frames.

Frame 000000 comes from mmdet3d's ``kitti_infos_train.pkl`` (3 x 4), frame 000007 from its
``kitti_infos_mono3d.coco.json`` (4 x 4, as v2 infos store ``cam2img``): two drives, two
calibrations. Plain nested lists; build tensors / arrays of the dtype a test needs.
"""
KITTI_P2_000000 = [[707.0493, 0.0, 604.0814, 45.75831],
                   [0.0, 707.0493, 180.5066, -0.3454157],
                   [0.0, 0.0, 1.0, 0.004981016]]
KITTI_P2_000007 = [[721.5377, 0.0, 609.5593, 44.85728],
                   [0.0, 721.5377, 172.854, 0.2163791],
                   [0.0, 0.0, 1.0, 0.002745884],
                   [0.0, 0.0, 0.0, 1.0]]
#: KITTI image size (width, height) of both frames.
KITTI_IMAGE_SIZE = (1242, 375)
