"""SMOKE / IPD3D regression priors from training infos, printed as a config snippet.

    python -m mono3d_plugins.cli.ipd3d_priors data/nuscenes/nuscenes_infos_train.pkl \\
        --classes car truck trailer bus construction_vehicle bicycle motorcycle \\
                  pedestrian traffic_cone barrier --json work_dirs/nus_priors.json

prints ``bbox_coder = dict(type='SMOKECoder', base_depth=(mean, std),
base_dims=((l, h, w), ...), code_size=7)`` (see :mod:`mono3d_plugins.ipd3d.priors`).
"""
import argparse
import json
import sys
from pathlib import Path


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        prog='python -m mono3d_plugins.cli.ipd3d_priors', description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('info_files', nargs='+', type=Path, help='mmdet3d v2 info files')
    parser.add_argument('--classes', nargs='+', default=None,
                        help="class names in the head's label order "
                             '(default: the categories of the first info file)')
    parser.add_argument('--cam-key', nargs='+', default=None,
                        help='cameras of cam_instances to use (default: all)')
    parser.add_argument('--json', type=Path, default=None, help='also write the priors here')
    parser.add_argument('--decimals', type=int, default=2, help='rounding of the snippet')
    parser.add_argument('--code-size', type=int, default=7, help='SMOKECoder code_size')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    from mono3d_plugins.ipd3d.priors import compute_smoke_priors, smoke_coder_config

    try:
        priors = compute_smoke_priors(args.info_files, args.classes, args.cam_key)
    except (ValueError, FileNotFoundError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(priors, indent=2) + '\n')
    sys.stdout.write(smoke_coder_config(priors, args.decimals, args.code_size))
    return 0


if __name__ == '__main__':
    sys.exit(main())
