"""A hand-made KITTI tracking split folder (written from numbers chosen here, no copied data)."""
import math

import cv2
import numpy as np

TR_VELO_CAM = np.array([[0., -1., 0., 0.], [0., 0., -1., -0.08], [1., 0., 0., -0.27]])
ROT_5DEG = math.radians(5.)
R_RECT = np.array([[math.cos(ROT_5DEG), 0., math.sin(ROT_5DEG)], [0., 1., 0.],
                   [-math.sin(ROT_5DEG), 0., math.cos(ROT_5DEG)]])


def write_kitti_tracking(root):
    """One sequence, three frames: the ego drives 1 m east per frame (Mercator x), then 1 m
    north with a 90 degree turn; a car (id 0), a van (not a class) and a DontCare row."""
    for sub in ('label_02', 'calib', 'oxts', 'image_02/0000'):
        (root / sub).mkdir(parents=True)
    lat0, lon0, er = 48.0, 11.0, 6378137.
    scale = math.cos(math.radians(lat0))
    dlon = 180. / (math.pi * er * scale)
    my0 = scale * er * math.log(math.tan((90 + lat0) * math.pi / 360))
    lat_north = 360. / math.pi * math.atan(math.exp((my0 + 1.) / (scale * er))) - 90.
    oxts = [[lat0, lon0, 0., 0., 0., 0.], [lat0, lon0 + dlon, 0., 0., 0., 0.],
            [lat_north, lon0 + dlon, 0., 0., 0., math.pi / 2]]
    (root / 'oxts/0000.txt').write_text(''.join(
        ' '.join(f'{v:.12f}' for v in row + [0.] * 24) + '\n' for row in oxts))
    p2 = '700 0 600 45 0 700 180 0.2 0 0 1 0.003'
    calib = [f'P{i}: {p2}' for i in range(4)]
    calib += ['R_rect ' + ' '.join(map(str, R_RECT.ravel())),
              'Tr_velo_cam ' + ' '.join(map(str, TR_VELO_CAM.ravel())),
              'Tr_imu_velo 1 0 0 -0.8 0 1 0 0.3 0 0 1 -0.9']
    (root / 'calib/0000.txt').write_text('\n'.join(calib) + '\n')
    rows = ['0 0 Car 0 0 -1.5 100 150 200 220 1.5 1.6 3.9 1.0 1.7 20.0 -1.5',
            '0 -1 DontCare -1 -1 -10 0 0 10 10 -1 -1 -1 -1000 -1000 -1000 -10',
            '0 3 Van 0 0 0.1 300 150 400 220 2.0 1.8 4.5 -3.0 1.7 25.0 0.0',
            '2 0 Car 0 1 -1.5 110 150 210 220 1.5 1.6 3.9 1.0 1.7 19.0 -1.5']
    (root / 'label_02/0000.txt').write_text('\n'.join(rows) + '\n')
    for f in range(3):
        cv2.imwrite(str(root / f'image_02/0000/{f:06d}.png'), np.zeros((40, 60, 3), np.uint8))
