"""The house rules of docs/adding_a_plugin.md, read from the source: no paper room imports
another, the floors import no room, ``geometry/`` imports nothing of the mm stack, and each
room's ``__init__`` names what it registers."""
import ast
import importlib
from pathlib import Path
from typing import Dict, Set

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'mono3d_plugins'
ROOMS = ('ipd3d', 'gac3d', 'monovpr', 'prt', 'imvoxelgnet')
FLOORS = ('geometry', 'ops', 'synthetic', 'evaluation', 'compat', 'datasets')
MM_STACK = ('mmengine', 'mmcv', 'mmdet', 'mmdet3d')


def imported_modules(source: str, module: str) -> Set[str]:
    """Absolute names of the modules that ``source`` (the text of ``module``, a dotted name
    such as ``mono3d_plugins.gac3d.head``) imports, relative imports resolved."""
    package = module.split('.')[:-1]
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                prefix = '.'.join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            names.add(prefix)
            names.update(f'{prefix}.{alias.name}' for alias in node.names)
    return names


def package_imports() -> Dict[str, Set[str]]:
    """``{subpackage: modules its files import}`` for every subpackage of mono3d_plugins."""
    found: Dict[str, Set[str]] = {}
    for path in PACKAGE.rglob('*.py'):
        rel = path.relative_to(PACKAGE)
        if len(rel.parts) < 2 or rel.parts[0].startswith('.'):
            continue
        module = '.'.join(('mono3d_plugins', *rel.with_suffix('').parts))
        found.setdefault(rel.parts[0], set()).update(
            imported_modules(path.read_text(), module))
    return found


def violations(imports: Dict[str, Set[str]]):
    """The broken rules, as readable strings (empty when the layering holds)."""
    bad = []
    for sub, names in sorted(imports.items()):
        targets = {n.split('.')[1] for n in names
                   if n.startswith('mono3d_plugins.') and len(n.split('.')) > 1}
        if sub in ROOMS:
            bad += [f'room {sub} imports room {t}' for t in sorted(targets & set(ROOMS) - {sub})]
        if sub in FLOORS:
            bad += [f'floor {sub} imports room {t}' for t in sorted(targets & set(ROOMS))]
        if sub == 'geometry':
            bad += [f'geometry imports {n}' for n in sorted(names)
                    if n.split('.')[0] in MM_STACK]
    return bad


def test_checker_sees_relative_and_absolute_imports():
    names = imported_modules('from ..gac3d.head import X\nimport mmdet3d.registry\n'
                             'from . import cameras\n', 'mono3d_plugins.ipd3d.neck')
    assert {'mono3d_plugins.gac3d.head', 'mono3d_plugins.gac3d.head.X', 'mmdet3d.registry',
            'mono3d_plugins.ipd3d.cameras'} <= names
    assert violations({'ipd3d': names}) == ['room ipd3d imports room gac3d']
    assert violations({'geometry': {'mmengine.structures'}, 'ops': {'mono3d_plugins.prt'}}) == [
        'geometry imports mmengine.structures', 'floor ops imports room prt']


@pytest.mark.parametrize('rule', ['rooms', 'floors', 'geometry'])
def test_package_keeps_its_layering(rule):
    imports = package_imports()
    assert {'geometry', 'ipd3d', 'gac3d'} <= set(imports)
    prefix = {'rooms': 'room ', 'floors': 'floor ', 'geometry': 'geometry '}[rule]
    assert [v for v in violations(imports) if v.startswith(prefix)] == []


@pytest.mark.parametrize('room', [r for r in ROOMS if (PACKAGE / r).is_dir()])
def test_room_docstring_lists_what_it_registers(room):
    from mmdet3d import registry
    registered = {name for kind in ('MODELS', 'TRANSFORMS', 'DATASETS', 'METRICS',
                                    'TASK_UTILS', 'HOOKS')
                  for name, cls in getattr(registry, kind).module_dict.items()
                  if getattr(cls, '__module__', '').startswith(f'mono3d_plugins.{room}.')}
    assert registered, f'room {room} registers nothing'
    doc = importlib.import_module(f'mono3d_plugins.{room}').__doc__
    assert [name for name in sorted(registered) if name not in doc] == []
