"""Every import-time change mono3d_plugins makes to upstream behaviour, in one place.

``import mono3d_plugins`` imports this package, which calls :func:`apply` (idempotent):

- :mod:`.config_scope`: ``_base_ = ['mono3d_plugins::...']`` resolves in mmengine 0.10
  configs (also installed at interpreter start-up by ``mono3d_plugins.pth``, which runs
  that file with the standard library only, before any config is parsed).
- :mod:`.checkpoint`: mmengine checkpoints load under torch's ``weights_only=True``
  default (``load_from`` / ``resume``; mmengine#1655) by allowlisting the exact globals
  they contain; full unpickling of trusted files is an explicit opt-in
  (``MONO3D_TRUSTED_CHECKPOINTS=1``).
- :mod:`.dist`: ``launcher='pytorch'`` training on a CPU-only torch (``gloo`` instead of
  ``nccl``, no CUDA calls, no DDP ``device_ids``).
- :mod:`.kitti_rotated_iou`: ``KittiMetric`` / ``kitti_eval`` BEV and 3D AP without CUDA
  (upstream's rotated IoU is a numba.cuda kernel) through
  :func:`mono3d_plugins.evaluation.rotate_iou_cpu_eval`.
- :mod:`.focal_loss_cpu`: mmdet's sigmoid ``FocalLoss`` accepts negative (background)
  labels on the CPU as mmcv's CUDA kernel does (upstream ``ImVoxelHead`` needs it to train).
- :mod:`.diff_iou_rotated_cpu`: mmcv's differentiable rotated IoU (mmdet3d's
  ``RotatedIoU3DLoss``, ``ImVoxelHead``'s box loss) on the CPU.
- :mod:`.nms3d_cpu`: mmcv's ``nms3d`` / ``nms3d_normal`` (``ImVoxelHead.predict``) on the CPU.

Each fix is a no-op where the stack does not need it. :func:`status` lists them with what
each patches and whether (and why) it is in effect in this process; ``python -m
mono3d_plugins.compat`` prints that table. docs/compat.md documents them.
"""
from typing import List, NamedTuple

from . import (
    checkpoint,
    config_scope,
    diff_iou_rotated_cpu,
    dist,
    focal_loss_cpu,
    kitti_rotated_iou,
    nms3d_cpu,
)
from .checkpoint import (
    TRUSTED_CHECKPOINTS_ENV,
    allow_unsafe_checkpoint_loading,
    checkpoint_safe_globals,
    register_checkpoint_safe_globals,
)

#: The fixes in the order :func:`apply` applies them: ``(name, module, apply function)``.
FIXES = (('config_scope', config_scope, config_scope.install),
         ('checkpoint', checkpoint, checkpoint.apply),
         ('dist', dist, dist.apply),
         ('kitti_rotated_iou', kitti_rotated_iou, kitti_rotated_iou.apply),
         ('focal_loss_cpu', focal_loss_cpu, focal_loss_cpu.apply),
         ('diff_iou_rotated_cpu', diff_iou_rotated_cpu, diff_iou_rotated_cpu.apply),
         ('nms3d_cpu', nms3d_cpu, nms3d_cpu.apply))


class CompatFix(NamedTuple):
    """One entry of :func:`status`."""

    name: str  #: short name, also the module ``mono3d_plugins.compat.<name>``
    active: bool  #: whether it changes upstream behaviour in this process
    reason: str  #: why it is (or is not) in effect here
    patches: str  #: the upstream names it replaces or extends


def apply():
    """Apply every fix; safe to call more than once."""
    for _, _, apply_fix in FIXES:
        apply_fix()


def status() -> List[CompatFix]:
    """What each fix patches, and whether and why it is in effect in this process."""
    return [CompatFix(name, *module.state(), module.PATCHES) for name, module, _ in FIXES]


def format_status() -> str:
    """:func:`status` as a plain-text table, one fix per line."""
    return '\n'.join(f'{fix.name:<18} {"active" if fix.active else "inactive":<9} '
                     f'{fix.reason}\n{"":<28} patches {fix.patches}' for fix in status())


apply()

__all__ = ['FIXES', 'TRUSTED_CHECKPOINTS_ENV', 'CompatFix', 'allow_unsafe_checkpoint_loading',
           'apply', 'checkpoint_safe_globals', 'format_status',
           'register_checkpoint_safe_globals', 'status']
