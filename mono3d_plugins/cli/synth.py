"""``mono3d-synth``: generate a synthetic world (images, depth maps, mmdet3d infos).

Example::

    mono3d-synth --out data/synth --frames 200 --cameras kitti,nus_front,nus_rear --seed 0
"""
import argparse
import sys
from typing import List, Optional

from mono3d_plugins.cli.generators import generate_or_usage_error


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``mono3d-synth``."""
    from mono3d_plugins.synthetic import PRESETS, TAXONOMIES

    parser = argparse.ArgumentParser(
        prog='mono3d-synth',
        description='Render seeded synthetic 3D-box scenes and write mmdet3d v2 info files '
                    '(<camera>_infos_{train,val}.pkl, and mv_infos_{train,val}.pkl for '
                    'several cameras or the nuscenes taxonomy).')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument('--frames', type=int, required=True, help='number of train frames (> 0)')
    parser.add_argument('--val-frames', type=int, default=None,
                        help='number of val frames (>= 0; default: max(1, frames // 4))')
    parser.add_argument('--cameras', default='kitti',
                        help='comma-separated camera presets: ' + ', '.join(PRESETS))
    parser.add_argument('--seed', type=int, default=0, help='world seed (>= 0)')
    parser.add_argument('--taxonomy', default='kitti', choices=sorted(TAXONOMIES))
    parser.add_argument('--no-progress', action='store_true', help='hide the progress bar')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; returns the exit status (2 for bad arguments)."""
    from mono3d_plugins.synthetic import generate

    parser = build_parser()
    args = parser.parse_args(argv)
    cameras = [c.strip() for c in args.cameras.split(',') if c.strip()]
    paths = generate_or_usage_error(parser, generate, args.out, args.frames, cameras=cameras,
                                    seed=args.seed, val_frames=args.val_frames,
                                    taxonomy=args.taxonomy, progress=not args.no_progress)
    for key, path in paths.items():
        print(f'{key}: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
