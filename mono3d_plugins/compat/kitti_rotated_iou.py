"""CPU path for KITTI BEV / 3D AP in mmdet3d (``KittiMetric``, ``kitti_eval``).

The rotated-IoU maths is :func:`mono3d_plugins.evaluation.rotated_iou.rotate_iou_cpu_eval`
(a metric implementation); this module only routes upstream's evaluation to it.

Why
    ``mmdet3d.evaluation.functional.kitti_utils.eval`` computes BEV and 3D overlaps with
    ``rotate_iou.rotate_iou_gpu_eval``, a ``numba.cuda`` kernel. Without a CUDA driver the
    module ``mmdet3d.evaluation.functional.kitti_utils.rotate_iou`` cannot even be imported
    (its kernel is declared with an explicit signature, so numba compiles it at import and
    raises ``CudaSupportError``), hence ``KittiMetric`` / ``kitti_eval`` fail as soon as they
    evaluate ``bev`` or ``3d``. Only ``NUMBA_ENABLE_CUDASIM=1`` runs them, very slowly.

What
    :func:`apply` makes that module's ``rotate_iou_gpu_eval`` a shim with
    the upstream signature ``(boxes, query_boxes, criterion=-1, device_id=0)`` that calls
    :func:`~mono3d_plugins.evaluation.rotated_iou.rotate_iou_cpu_eval` (``device_id`` is
    accepted and ignored). If the real module is already imported, its attribute is replaced;
    otherwise a stand-in module holding only the shim is registered under the module's name
    in ``sys.modules`` (and as the ``rotate_iou`` attribute of ``kitti_utils``), so the real
    one is never imported. ``bev_box_overlap`` and ``d3_box_overlap`` import the function *at
    call time* (``from .rotate_iou import rotate_iou_gpu_eval`` in their bodies), which
    resolves through ``sys.modules``: every KITTI evaluation after the install takes the CPU
    path. Nothing else in mmdet3d uses that module.

When
    At ``import mono3d_plugins`` (hence with ``custom_imports=['mono3d_plugins']``), through
    :func:`mono3d_plugins.compat.apply`, if
    ``numba.cuda.is_available()`` is False, or if the environment variable
    ``MONO3D_FORCE_CPU_IOU=1`` is set. With CUDA available and no override the GPU kernel is
    left untouched. Calling it again is a no-op.

The CPU function agrees with the CUDA kernel to float32 rounding on boxes in general position.
It is exact where the kernel is not: for coincident or collinear edges (e.g. a detection equal
to its ground truth) the kernel's float32 point-in-box and strict segment-crossing tests can
drop intersection vertices, so ``IoU(b, b)`` comes out 0, 1/3 or 1 depending on the box (a
long-known issue of this kernel, e.g. OpenPCDet#972, second.pytorch#90). Set
``MONO3D_FORCE_CPU_IOU=1`` to use the exact CPU path on a CUDA machine too.
"""
import os
import sys
import types

from ..evaluation.rotated_iou import rotate_iou_cpu_eval

__all__ = ['FORCE_CPU_ENV', 'PATCHES', 'ROTATE_IOU_MODULE', 'apply', 'state']

#: Environment variable that forces the CPU path when set to ``1``.
FORCE_CPU_ENV = 'MONO3D_FORCE_CPU_IOU'
#: The upstream module whose ``rotate_iou_gpu_eval`` the KITTI evaluation imports.
ROTATE_IOU_MODULE = 'mmdet3d.evaluation.functional.kitti_utils.rotate_iou'
#: What :func:`apply` changes upstream (listed by :func:`mono3d_plugins.compat.status`).
PATCHES = f'{ROTATE_IOU_MODULE}.rotate_iou_gpu_eval (a stand-in module if unimportable)'


def _rotate_iou_gpu_eval_on_cpu(boxes, query_boxes, criterion=-1, device_id=0):
    """Upstream ``rotate_iou_gpu_eval`` signature; runs :func:`rotate_iou_cpu_eval`.

    Args:
        boxes (np.ndarray): ``(N, 5)`` BEV boxes ``(x, y, w, h, angle)``.
        query_boxes (np.ndarray): ``(K, 5)`` BEV boxes.
        criterion (int): See :func:`rotate_iou_cpu_eval`. Defaults to -1.
        device_id (int): Ignored (the CUDA device upstream). Defaults to 0.

    Returns:
        np.ndarray: ``(N, K)`` float32 overlaps.
    """
    return rotate_iou_cpu_eval(boxes, query_boxes, criterion)


def apply():
    """Route mmdet3d's KITTI rotated IoU to the CPU when CUDA is unavailable or forced.

    See the module docstring for why, what and when. Idempotent.

    Returns:
        bool: True if the CPU function is (now or already) in place, False if the CUDA kernel
        was kept because ``numba.cuda`` is available and ``MONO3D_FORCE_CPU_IOU`` is not ``1``.
    """
    from mmdet3d.evaluation.functional import kitti_utils
    from numba import cuda

    module = sys.modules.get(ROTATE_IOU_MODULE)
    if getattr(module, 'rotate_iou_gpu_eval', None) is _rotate_iou_gpu_eval_on_cpu:
        return True
    if os.environ.get(FORCE_CPU_ENV) != '1' and cuda.is_available():
        return False
    if module is None:
        module = types.ModuleType(
            ROTATE_IOU_MODULE,
            'Stand-in installed by mono3d_plugins.compat.kitti_rotated_iou: '
            'rotate_iou_gpu_eval runs mono3d_plugins.evaluation.rotate_iou_cpu_eval on the CPU.')
        sys.modules[ROTATE_IOU_MODULE] = module
        kitti_utils.rotate_iou = module
    module.rotate_iou_gpu_eval = _rotate_iou_gpu_eval_on_cpu
    return True


def state():
    """``(active, reason)``: whether upstream's KITTI evaluation runs the CPU IoU here."""
    module = sys.modules.get(ROTATE_IOU_MODULE)
    if getattr(module, 'rotate_iou_gpu_eval', None) is not _rotate_iou_gpu_eval_on_cpu:
        return False, 'numba finds a CUDA device: the upstream kernel is kept'
    if os.environ.get(FORCE_CPU_ENV) == '1':
        return True, f'{FORCE_CPU_ENV}=1 selects the exact CPU rotated IoU'
    return True, 'numba finds no CUDA device, so the upstream kernel cannot run'
