"""Small, targeted fixes that let mmengine 0.10.7 run on current torch builds.

``import mono3d_plugins`` imports this package, which applies (idempotently):

- :mod:`.checkpoint`: mmengine checkpoints load under torch's
  ``weights_only=True`` default (``load_from`` / ``resume``; mmengine#1655)
  by allowlisting the exact globals they contain; full unpickling of trusted
  files is an explicit opt-in (``MONO3D_TRUSTED_CHECKPOINTS=1``).
- :mod:`.dist`: ``launcher='pytorch'`` training on a CPU-only torch
  (``gloo`` instead of ``nccl``, no CUDA calls, no DDP ``device_ids``).

Each fix is a no-op where the stack does not need it.
"""
from . import checkpoint, dist
from .checkpoint import (
    TRUSTED_CHECKPOINTS_ENV,
    allow_unsafe_checkpoint_loading,
    checkpoint_safe_globals,
    register_checkpoint_safe_globals,
)


def apply():
    """Apply every fix; safe to call more than once."""
    checkpoint.apply()
    dist.apply()


apply()

__all__ = ['TRUSTED_CHECKPOINTS_ENV', 'allow_unsafe_checkpoint_loading', 'apply',
           'checkpoint_safe_globals', 'register_checkpoint_safe_globals']
