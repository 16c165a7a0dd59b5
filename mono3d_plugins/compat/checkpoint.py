"""Load mmengine checkpoints under torch's ``weights_only=True`` default.

Why: torch >= 2.6 defaults ``torch.load(weights_only=True)``, which only
unpickles tensors, containers and allowlisted globals. mmengine 0.10.7's
``CheckpointLoader`` calls ``torch.load`` without ``weights_only``, and every
checkpoint its ``Runner`` saves holds more than tensors, so ``load_from=...``,
``resume=True`` and ``mim test --checkpoint`` fail with "Weights only load
failed" (mmengine issue #1655; fixed only on mmengine main).

What: instead of switching the safety off, :func:`register_checkpoint_safe_globals`
allowlists (``torch.serialization.add_safe_globals``) exactly the globals a
``Runner`` checkpoint contains, found by saving checkpoints with a real Runner
and reading them with ``torch.serialization.get_unsafe_globals_in_checkpoint``
plus a ``weights_only`` load (which also names the classes that pickle's BUILD
instantiates without a GLOBAL, such as numpy's concrete dtype classes):

- ``meta.dataset_meta`` / ``message_hub.runtime_info`` (e.g. ``eta``) /
  metric values hold numpy scalars, pickled as
  ``numpy.core.multiarray.scalar(numpy.dtype(...), raw_bytes)``;
- ``message_hub.log_scalars`` holds :class:`mmengine.logging.HistoryBuffer`
  objects whose ``_log_history`` / ``_count_history`` are float64 / int64
  arrays, pickled as ``numpy.core.multiarray._reconstruct(numpy.ndarray, ...)``
  followed by a BUILD of the array and of its dtype (hence the concrete
  ``numpy.dtypes.Float64DType`` / ``Int64DType`` classes);
- ``HistoryBuffer.__getstate__`` stores its statistic methods, which protocol 2
  pickles as ``builtins.getattr(HistoryBuffer, 'mean')``. A real
  ``builtins.getattr`` would let a crafted file reach arbitrary attributes, so
  that name is mapped to :func:`_history_buffer_statistic`, which resolves
  only those four methods.

The numpy entries are registered under both pickle paths,
``numpy.core.multiarray.*`` (written by numpy 1.x) and
``numpy._core.multiarray.*`` (numpy 2.x), so checkpoints from either load.
Beyond the float64 / int64 dtypes mmengine itself writes, the other
fixed-width numeric dtype classes (bool, int, uint, float, complex) are
allowlisted because user metrics (a float32 value computed with numpy becomes
the ``best_score`` of ``CheckpointHook(save_best=...)``) and dataset metainfo
carry them; they are plain data with no code. Object, string and structured
dtypes are not.

When: :func:`apply` runs at ``import mono3d_plugins``; it is idempotent. For
files you trust that hold other Python objects, opt in to full unpickling with
``MONO3D_TRUSTED_CHECKPOINTS=1`` or :func:`allow_unsafe_checkpoint_loading`.
"""
import logging
import os
import pickle

import numpy as np
import torch
from mmengine.logging import HistoryBuffer, print_log

#: Environment variable that opts in to full (unsafe) unpickling at import.
TRUSTED_CHECKPOINTS_ENV = 'MONO3D_TRUSTED_CHECKPOINTS'

#: torch's own switch: ``torch.load`` calls that do not pass ``weights_only``
#: (all of mmengine's) unpickle everything while it is set.
_TORCH_FORCE_NO_WEIGHTS_ONLY_ENV = 'TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD'

#: What :func:`apply` changes upstream (listed by :func:`mono3d_plugins.compat.status`).
PATCHES = ('torch.serialization safe globals (add_safe_globals); with '
           f'{TRUSTED_CHECKPOINTS_ENV}=1 also TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1')

#: The statistics ``HistoryBuffer._set_default_statistics`` registers; the only
#: attributes ``getattr`` may resolve while unpickling.
_HISTORY_BUFFER_STATISTICS = ('min', 'max', 'current', 'mean')

#: numpy scalar types whose dtype classes are allowlisted (see module docstring).
_NUMERIC_SCALAR_TYPES = (np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8,
                         np.uint16, np.uint32, np.uint64, np.float16, np.float32,
                         np.float64, np.complex64, np.complex128)


def _history_buffer_statistic(owner, name):
    """Stand-in for ``builtins.getattr`` during ``weights_only`` unpickling.

    ``HistoryBuffer`` pickles its statistic methods as
    ``getattr(HistoryBuffer, 'min')``; this resolves exactly those and refuses
    anything else, so a crafted checkpoint cannot walk attributes.
    """
    if owner is HistoryBuffer and name in _HISTORY_BUFFER_STATISTICS:
        return getattr(HistoryBuffer, name)
    raise pickle.UnpicklingError(
        f'refusing getattr({owner!r}, {name!r}) in a weights_only checkpoint load: only '
        f'HistoryBuffer.{{{", ".join(_HISTORY_BUFFER_STATISTICS)}}} are allowed. If you '
        f'trust the file, set {TRUSTED_CHECKPOINTS_ENV}=1 (unsafe for untrusted files).')


def _numpy_multiarray():
    """numpy's ``multiarray`` module without numpy 2's ``numpy.core`` warning."""
    if int(np.__version__.split('.')[0]) >= 2:
        from numpy._core import multiarray
    else:
        from numpy.core import multiarray
    return multiarray


def checkpoint_safe_globals():
    """Return the ``add_safe_globals`` entries an mmengine Runner checkpoint needs.

    Entries are classes/functions or ``(object, 'pickled.path')`` pairs (see the
    module docstring for why each is there).
    """
    multiarray = _numpy_multiarray()
    entries = [np.ndarray, np.dtype, HistoryBuffer,
               (_history_buffer_statistic, 'builtins.getattr')]
    for prefix in ('numpy.core.multiarray', 'numpy._core.multiarray'):
        entries += [(multiarray.scalar, f'{prefix}.scalar'),
                    (multiarray._reconstruct, f'{prefix}._reconstruct')]
    entries += [type(np.dtype(t)) for t in _NUMERIC_SCALAR_TYPES]
    return entries


def register_checkpoint_safe_globals():
    """Allowlist :func:`checkpoint_safe_globals` for ``weights_only`` loads.

    Idempotent (torch keeps the allowlist as a set). A no-op on torch < 2.4,
    which has no allowlist and does not default to ``weights_only=True``.
    """
    if hasattr(torch.serialization, 'add_safe_globals'):
        torch.serialization.add_safe_globals(checkpoint_safe_globals())


def allow_unsafe_checkpoint_loading():
    """Make mmengine's checkpoint loading unpickle everything (DANGEROUS).

    Only for checkpoints you trust completely: unpickling can run arbitrary code,
    so a malicious file gets full control of the process. Use it for files that
    hold Python objects beyond the allowlist (e.g. old model-zoo checkpoints
    with custom classes in ``meta``). It sets torch's
    ``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1``, which applies to every ``torch.load``
    call in this process (and in processes it starts) that does not pass
    ``weights_only`` itself; calls passing ``weights_only=True`` stay safe.
    Equivalent to starting with ``MONO3D_TRUSTED_CHECKPOINTS=1``.
    """
    os.environ[_TORCH_FORCE_NO_WEIGHTS_ONLY_ENV] = '1'
    print_log('mono3d_plugins: weights_only checkpoint safety is OFF; torch.load '
              'unpickles arbitrary objects (only load checkpoints you trust)',
              logger='current', level=logging.WARNING)


def apply():
    """Register the safe globals; opt in to unsafe loading if the env var asks."""
    register_checkpoint_safe_globals()
    if os.environ.get(TRUSTED_CHECKPOINTS_ENV, '0').lower() in ('1', 'true', 'yes', 'y'):
        allow_unsafe_checkpoint_loading()


def state():
    """``(active, reason)``: whether Runner checkpoints load under ``weights_only`` here."""
    if os.environ.get(_TORCH_FORCE_NO_WEIGHTS_ONLY_ENV) == '1':
        return True, ('UNSAFE: torch.load unpickles everything (trusted checkpoints opted in '
                      f'with {TRUSTED_CHECKPOINTS_ENV}=1 or allow_unsafe_checkpoint_loading)')
    if not hasattr(torch.serialization, 'get_safe_globals'):
        return False, 'this torch (< 2.5) has no inspectable weights_only allow-list'
    if HistoryBuffer not in torch.serialization.get_safe_globals():
        return False, 'the allow-list entries are not registered (call apply())'
    return True, ('torch >= 2.6 defaults to weights_only=True and mmengine 0.10.7 saves numpy '
                  'and HistoryBuffer objects (mmengine#1655): exactly those are allow-listed')
