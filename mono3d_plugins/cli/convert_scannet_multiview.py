"""``mono3d-convert scannet-multiview``: ScanNet posed images + mmdet3d infos -> multi-view infos.

The subcommand is added to ``mono3d-convert`` by :mod:`mono3d_plugins.cli.convert`.

Example (after mmdet3d's ScanNet preparation and ``extract_posed_images.py``)::

    mono3d-convert scannet-multiview --data-root data/scannet \\
        --infos data/scannet/scannet_infos_train.pkl \\
        --out data/scannet/scannet_multiview_infos_train.pkl

See :mod:`mono3d_plugins.imvoxelgnet.scannet_converter` for the formats.
"""
import argparse


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``scannet-multiview`` subcommand to ``mono3d-convert``'s subparsers."""
    parser = subparsers.add_parser(
        'scannet-multiview',
        help='ScanNet posed_images + mmdet3d ScanNet infos -> ImVoxelGNet multi-view infos',
        description='Attach every valid posed view (K, axis-aligned depth2img) of each scene '
                    'to mmdet3d ScanNet infos; views without a finite rigid pose are dropped '
                    'and counted.')
    parser.add_argument('--data-root', required=True,
                        help='folder holding posed_images/ (view paths are relative to it)')
    parser.add_argument('--infos', required=True, help='mmdet3d v2 ScanNet info file (.pkl)')
    parser.add_argument('--out', required=True, help='multi-view info file to write (.pkl)')
    parser.add_argument('--posed-dir', default='posed_images',
                        help='posed images folder under --data-root (default: posed_images)')
    parser.add_argument('--max-views', type=int, default=None,
                        help='keep at most this many evenly spaced views per scene')
    parser.set_defaults(func=_run)
    return parser


def _run(args: argparse.Namespace) -> int:
    from mono3d_plugins.imvoxelgnet.scannet_converter import convert_scannet_multiview

    counts = convert_scannet_multiview(args.infos, args.data_root, args.out,
                                       posed_dir=args.posed_dir, max_views=args.max_views)
    print(', '.join(f'{key}: {value}' for key, value in counts.items()))
    print(f'written: {args.out}')
    return 0
