"""``mono3d-synth-mesh``: write the synthetic mesh world in ApolloCar3D's raw layout.

Example::

    mono3d-synth-mesh --out data/synth_apollo --train 40 --val 10 --seed 0
    mono3d-convert apollocar3d --root data/synth_apollo --out data/synth_apollo/infos

See :mod:`mono3d_plugins.synthetic.mesh_world`.
"""
import argparse
import sys
from typing import List, Optional

from mono3d_plugins.cli.generators import generate_or_usage_error


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``mono3d-synth-mesh``."""
    parser = argparse.ArgumentParser(
        prog='mono3d-synth-mesh',
        description='Render a seeded synthetic world of car meshes (one topology) and write '
                    "it in ApolloCar3D's raw layout (images/, car_poses/, car_models/, split/, "
                    'camera.json, synthetic_world.npz).')
    parser.add_argument('--out', required=True, help='output root')
    parser.add_argument('--train', type=int, default=40, help='train images (default 40)')
    parser.add_argument('--val', type=int, default=10, help='val images (default 10)')
    parser.add_argument('--seed', type=int, default=0, help='world seed (>= 0)')
    parser.add_argument('--width', type=int, default=256, help='image width in px (default 256)')
    parser.add_argument('--models', type=int, default=8, help='number of car models (default 8)')
    parser.add_argument('--min-cars', type=int, default=1, help='cars per image, at least')
    parser.add_argument('--max-cars', type=int, default=5, help='cars per image, at most')
    parser.add_argument('--no-progress', action='store_true', help='hide the progress bar')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; returns the exit status (2 for bad arguments)."""
    from mono3d_plugins.synthetic.mesh_world import generate_mesh_world

    parser = build_parser()
    args = parser.parse_args(argv)
    out = generate_or_usage_error(parser, generate_mesh_world, args.out, train=args.train,
                                  val=args.val, seed=args.seed, width=args.width,
                                  num_models=args.models, min_cars=args.min_cars,
                                  max_cars=args.max_cars, progress=not args.no_progress)
    print(f'{out["root"]}: {len(out["images"])} images, car ids {out["car_ids"].tolist()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
