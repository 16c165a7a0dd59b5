"""mmengine checkpoints load through the real Runner under ``weights_only=True``.

A toy model trains 4 iterations (checkpoints every 2, best by a float32 score),
then a new Runner loads it (``load_from``) or resumes it (``resume=True``)
while torch's ``weights_only=True`` default stays in force for everything else.
"""
import os
import pickle
import shutil

import pytest
import torch
from mmengine.logging import HistoryBuffer
from mmengine.runner import Runner, load_checkpoint

from mono3d_plugins import compat
from mono3d_plugins.compat import checkpoint as ckpt_compat
from tests.support.toy import record_hook, toy_config


def _train(work_dir, max_iters, **overrides):
    runner = Runner.from_cfg(toy_config(work_dir, max_iters, **overrides))
    runner.train()
    return runner


@pytest.fixture(autouse=True)
def _weights_only_default():
    """Every test here runs with torch's ``weights_only=True`` default in force."""
    assert os.environ.get('TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD', '0').lower() in ('0', '')
    assert os.environ.get(compat.TRUSTED_CHECKPOINTS_ENV, '0') == '0'


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    """A 4-iteration run: its work_dir (iter_2/iter_4/best checkpoints) and weights."""
    work_dir = tmp_path_factory.mktemp('trained')
    runner = _train(work_dir, max_iters=4)
    return work_dir, {k: v.clone() for k, v in runner.model.state_dict().items()}


class _Payload:
    """Pickles as ``os.system(...)``: what a malicious checkpoint would run."""

    def __init__(self, command):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


class _AttributeWalk:
    """Pickles as ``getattr(HistoryBuffer, '__init__')``: the first step of a gadget chain."""

    def __reduce__(self):
        return getattr, (HistoryBuffer, '__init__')


class _TrustedObject:
    """A harmless custom class, as a trusted checkpoint's ``meta`` might hold."""

    def __init__(self, value):
        self.value = value


def test_runner_checkpoint_needs_exactly_the_registered_globals(trained):
    ckpt = trained[0] / 'iter_4.pth'
    assert torch.serialization.get_unsafe_globals_in_checkpoint(str(ckpt)) == []
    loaded = torch.load(ckpt)  # torch's default: weights_only=True
    assert isinstance(loaded['message_hub']['log_scalars']['train/loss'], HistoryBuffer)
    assert loaded['message_hub']['log_scalars']['train/loss'].mean() > 0
    assert type(loaded['message_hub']['runtime_info']['best_score']).__name__ == 'float32'

    saved = torch.serialization.get_safe_globals()
    torch.serialization.clear_safe_globals()
    try:
        unsafe = set(torch.serialization.get_unsafe_globals_in_checkpoint(str(ckpt)))
        with pytest.raises(pickle.UnpicklingError, match='Weights only load failed'):
            torch.load(ckpt)
    finally:
        torch.serialization.add_safe_globals(saved)
    assert unsafe == {'builtins.getattr', 'mmengine.logging.history_buffer.HistoryBuffer',
                      'numpy.core.multiarray._reconstruct', 'numpy.core.multiarray.scalar',
                      'numpy.dtype', 'numpy.ndarray'}


def test_load_from_restores_weights(trained, tmp_path):
    work_dir, weights = trained
    runner = Runner.from_cfg(toy_config(tmp_path, max_iters=4,
                                        load_from=str(work_dir / 'iter_4.pth')))
    metrics = runner.test()  # what `mim test ... --checkpoint` does
    loaded = runner.model.state_dict()
    assert loaded.keys() == weights.keys()
    for key, value in weights.items():
        assert torch.equal(loaded[key], value), key
    assert metrics['toy/score'] < 0


def test_resume_restores_iter_optimizer_and_schedulers(trained, tmp_path):
    work_dir = tmp_path / 'resumed'
    shutil.copytree(trained[0], work_dir)
    ckpt = torch.load(work_dir / 'iter_4.pth')
    runner = _train(work_dir, max_iters=6, resume=True)
    hook = record_hook(runner)
    assert hook.start_iter == 4 and runner.iter == 6
    assert hook.start_best_score == ckpt['message_hub']['runtime_info']['best_score']
    assert hook.start_schedulers == ckpt['param_schedulers']
    start, saved = hook.start_optimizer, ckpt['optimizer']
    assert start['param_groups'] == saved['param_groups']
    assert start['state'].keys() == saved['state'].keys()
    for idx, state in saved['state'].items():
        assert torch.equal(start['state'][idx]['momentum_buffer'], state['momentum_buffer'])

    uninterrupted = _train(tmp_path / 'uninterrupted', max_iters=6)
    for key, value in uninterrupted.model.state_dict().items():
        torch.testing.assert_close(runner.model.state_dict()[key], value, msg=key)


@pytest.mark.parametrize('payload, error', [(_Payload, 'posix.system'),
                                            (_AttributeWalk, 'refusing getattr')],
                         ids=['os.system', 'getattr'])
def test_malicious_pickles_are_still_rejected(tmp_path, payload, error):
    marker = tmp_path / 'pwned'
    path = tmp_path / 'evil.pth'
    obj = payload(f'touch {marker}') if payload is _Payload else payload()
    torch.save({'state_dict': {}, 'meta': obj}, path)
    with pytest.raises(pickle.UnpicklingError, match=error):
        torch.load(path)
    with pytest.raises(pickle.UnpicklingError, match=error):
        load_checkpoint(torch.nn.Linear(1, 1), str(path))  # mmengine's loader
    assert not marker.exists()


def test_trusted_opt_in_restores_full_unpickling(tmp_path, monkeypatch):
    path = tmp_path / 'trusted.pth'
    torch.save({'state_dict': {}, 'meta': _TrustedObject(3)}, path)
    with pytest.raises(pickle.UnpicklingError):
        torch.load(path)

    # '0' is torch's "off"; monkeypatch removes the variable again after the test.
    monkeypatch.setenv('TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD', '0')
    monkeypatch.setenv(compat.TRUSTED_CHECKPOINTS_ENV, '1')
    compat.apply()
    assert os.environ['TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD'] == '1'
    assert torch.load(path)['meta'].value == 3
    assert load_checkpoint(torch.nn.Linear(1, 1), str(path))['meta'].value == 3
    with pytest.raises(pickle.UnpicklingError):  # an explicit weights_only=True stays safe
        torch.load(path, weights_only=True)

    monkeypatch.setenv('TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD', '0')
    with pytest.raises(pickle.UnpicklingError):
        torch.load(path)


def test_apply_is_idempotent():
    before = len(torch.serialization.get_safe_globals())
    compat.apply()
    compat.apply()
    assert len(torch.serialization.get_safe_globals()) == before
    assert set(map(str, ckpt_compat.checkpoint_safe_globals())) <= set(
        map(str, torch.serialization.get_safe_globals()))
