"""``mono3d-demo``: 3D boxes on your own images, the camera given with them.

Examples::

    mono3d-demo 000007.png --config CFG --checkpoint CKPT --calib calib/000007.txt --out out/
    mono3d-demo front.jpg --config CFG --checkpoint CKPT --intrinsics 1266.4,1266.4,816.3,491.5 \\
        --out out/
    mono3d-demo img.png --config GAC3D_CFG --checkpoint CKPT --calib c.txt --depth d.png --out o/

Writes per image ``<stem>_boxes.png`` (projected 3D boxes, class colour and score),
``<stem>_bev.png`` (bird's-eye view) and ``<stem>.json`` (boxes in camera coordinates:
bottom centre x, y, z, size l, h, w, yaw, score, label). Bad input: a one-line error,
exit status 2, nothing written.
"""
import argparse
import sys
from typing import List, Optional


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``mono3d-demo``."""
    parser = argparse.ArgumentParser(
        prog='mono3d-demo', description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('images', nargs='+', metavar='IMAGE', help='image file(s)')
    parser.add_argument('--config', required=True, help='a monocular 3D detector config '
                        '(e.g. configs/quickstart/ipd3d_*.py, projects/GAC3D/configs/*.py)')
    parser.add_argument('--checkpoint', default=None,
                        help='weights (.pth) of that config; without: random weights')
    camera = parser.add_mutually_exclusive_group(required=True)
    camera.add_argument('--intrinsics', metavar='FX,FY,CX,CY',
                        help='pinhole intrinsics in pixels, the same for every image')
    camera.add_argument('--calib', metavar='KITTI_CALIB',
                        help='KITTI calib file (.txt with a P2 line, or mmdet3d .pkl / .json '
                             'with cam2img)')
    camera.add_argument('--nus-calib', metavar='CALIBRATED_SENSOR_JSON',
                        help='nuScenes calibrated_sensor record (camera_intrinsic)')
    parser.add_argument('--depth', nargs='+', metavar='DEPTH_PNG', default=None,
                        help='depth map(s) (uint16 PNG, metres x 256), one per image, for '
                             'configs that read external depth (GAC3D LoadDepthMap)')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument('--score-thr', type=float, default=0.3,
                        help='drop boxes scored lower (default 0.3)')
    parser.add_argument('--device', default='cpu', help='torch device (default cpu)')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; returns 0, or exits with status 2 and one line on bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from mono3d_plugins.apis import (
        Mono3DInputError,
        parse_intrinsics,
        read_image,
        read_kitti_calib,
        read_nuscenes_calib,
    )
    from mono3d_plugins.geometry.intrinsics import CameraInputError
    try:
        # cheap checks first, so that bad input fails before the model is built
        for image in args.images:
            read_image(image)
        if args.intrinsics is not None:
            camera = parse_intrinsics(args.intrinsics)
        elif args.calib is not None:
            camera = read_kitti_calib(args.calib)
        else:
            camera = read_nuscenes_calib(args.nus_calib)
        from mono3d_plugins.apis import Mono3DInferencer
        inferencer = Mono3DInferencer(args.config, args.checkpoint, device=args.device,
                                      score_thr=args.score_thr)
        if args.depth is not None and not inferencer.needs_depth:
            raise Mono3DInputError(f'--depth given but config {args.config} reads no depth '
                                   'map')
        result = inferencer(args.images, camera, depths=args.depth, out_dir=args.out)
    except (Mono3DInputError, CameraInputError) as exc:
        parser.exit(2, f'mono3d-demo: error: {" ".join(str(exc).split())}\n')
    for pred, paths in zip(result['predictions'], result['visualization']):
        print(f'{pred["image"]}: {len(pred["boxes"])} boxes -> {paths["image"]}, '
              f'{paths["bev"]}, {paths["json"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
