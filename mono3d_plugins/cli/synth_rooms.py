"""``mono3d-synth-rooms``: render synthetic multi-view ScanNet-like rooms.

Writes ``posed_images/<scene>/`` (intrinsic.txt, per-view .jpg + camera-to-world .txt) and
mmdet3d ScanNet infos ``scannet_infos_{train,val}.pkl`` (:mod:`mono3d_plugins.synthetic.rooms`),
ready for ``mono3d-convert scannet-multiview``. Example::

    mono3d-synth-rooms --out data/rooms --rooms 8 --views 20 --seed 0
    mono3d-convert scannet-multiview --data-root data/rooms \\
        --infos data/rooms/scannet_infos_train.pkl --out data/rooms/multiview_infos_train.pkl
"""
import argparse
import sys
from typing import List, Optional

from mono3d_plugins.cli.generators import generate_or_usage_error


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``mono3d-synth-rooms``."""
    parser = argparse.ArgumentParser(
        prog='mono3d-synth-rooms',
        description='Render seeded rooms with boxes of the 18 ScanNet classes from posed '
                    'cameras, in ScanNet\'s posed_images layout plus mmdet3d ScanNet infos.')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument('--rooms', type=int, required=True, help='train rooms (> 0)')
    parser.add_argument('--val-rooms', type=int, default=None,
                        help='val rooms (default: max(1, rooms // 4))')
    parser.add_argument('--views', type=int, default=20, help='views per room')
    parser.add_argument('--width', type=int, default=160)
    parser.add_argument('--height', type=int, default=120)
    parser.add_argument('--invalid-poses', type=int, default=1,
                        help='views per room written with a -inf pose, as in ScanNet')
    parser.add_argument('--seed', type=int, default=0)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; returns the exit status (2 for bad arguments)."""
    from mono3d_plugins.synthetic.rooms import generate_rooms

    parser = build_parser()
    args = parser.parse_args(argv)
    paths = generate_or_usage_error(parser, generate_rooms, args.out, args.rooms,
                                    val_rooms=args.val_rooms, views=args.views, width=args.width,
                                    height=args.height, seed=args.seed,
                                    invalid_poses=args.invalid_poses)
    for key, path in paths.items():
        print(f'{key}: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
