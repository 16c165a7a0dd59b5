"""Registries of the ``mono3d_plugins`` scope: empty children of mmdet3d's registries.

The plugins register their modules directly into ``mmdet3d.registry`` (configs
keep ``default_scope = 'mmdet3d'``). These children exist for one reason: mmengine
tags every dict of a base inherited as ``mono3d_plugins::...`` with
``_scope_='mono3d_plugins'`` and, when it builds one, imports
``mono3d_plugins.registry`` and looks for a registry of that scope. Each child
finds everything through its mmdet3d parent (and mmdet / mmengine above it).
"""
from mmdet3d import registry as _mmdet3d
from mmengine.registry import Registry

_KINDS = ('RUNNERS', 'RUNNER_CONSTRUCTORS', 'LOOPS', 'HOOKS', 'DATASETS', 'DATA_SAMPLERS',
          'TRANSFORMS', 'MODELS', 'MODEL_WRAPPERS', 'WEIGHT_INITIALIZERS', 'OPTIMIZERS',
          'OPTIM_WRAPPERS', 'OPTIM_WRAPPER_CONSTRUCTORS', 'PARAM_SCHEDULERS', 'METRICS',
          'EVALUATOR', 'TASK_UTILS', 'VISUALIZERS', 'VISBACKENDS', 'LOG_PROCESSORS',
          'INFERENCERS')


def _child(kind: str) -> Registry:
    parent = getattr(_mmdet3d, kind)
    return Registry(parent.name, parent=parent, scope='mono3d_plugins',
                    locations=['mono3d_plugins'])


RUNNERS, RUNNER_CONSTRUCTORS, LOOPS, HOOKS, DATASETS, DATA_SAMPLERS, TRANSFORMS, MODELS, \
    MODEL_WRAPPERS, WEIGHT_INITIALIZERS, OPTIMIZERS, OPTIM_WRAPPERS, \
    OPTIM_WRAPPER_CONSTRUCTORS, PARAM_SCHEDULERS, METRICS, EVALUATOR, TASK_UTILS, \
    VISUALIZERS, VISBACKENDS, LOG_PROCESSORS, INFERENCERS = map(_child, _KINDS)
