"""Start-up hook that lets mmengine resolve ``mono3d_plugins::`` config paths.

mmengine 0.10 resolves ``_base_ = ['<package>::<path>']`` only for the packages
in its hard-coded ``mmengine.config.utils.MODULE2PACKAGE``, finds the package
folder with ``get_installed_path`` (wrong for PEP 660 editable installs, where it
answers ``site-packages/<package>``), and parses a config's ``_base_`` list before
it imports the config's ``custom_imports``. So a user's config that inherits
``mono3d_plugins::_base_/...`` would fail under upstream's ``tools/train.py``
before any plugin code runs.

The wheel (and an editable install) puts ``mono3d_plugins.pth`` at the top of
site-packages; its one line runs this file (``mono3d_plugins/compat/config_scope.py``)
at interpreter start-up *without* importing the package (it locates the file with
``importlib.util.find_spec``, which does not execute ``__init__``). This file imports
only the standard library, and must keep doing so: it runs before anything else. When
``mmengine.config.config`` is first imported, it adds ``mono3d_plugins`` to
``MODULE2PACKAGE`` and makes that module's ``get_installed_path`` answer the real
package folder for ``mono3d_plugins`` (other packages: unchanged).
``import mono3d_plugins`` calls :func:`install` too (through
:func:`mono3d_plugins.compat.apply`), for environments without the ``.pth`` file.
"""
import importlib.abc
import importlib.util
import os
import site
import sys

_TARGET = 'mmengine.config.config'
_PACKAGE = 'mono3d_plugins'
#: The start-up hook file the wheel places at the top of site-packages.
STARTUP_HOOK = 'mono3d_plugins.pth'
#: What :func:`install` changes upstream (listed by :func:`mono3d_plugins.compat.status`).
PATCHES = ('mmengine.config.utils.MODULE2PACKAGE (adds mono3d_plugins) and '
           'mmengine.config.config.get_installed_path (answers the real package folder)')


def _package_dir() -> str:
    spec = importlib.util.find_spec(_PACKAGE)
    return spec.submodule_search_locations[0]


def register(config_module) -> None:
    """Teach an imported ``mmengine.config.config`` about ``mono3d_plugins`` (idempotent)."""
    sys.modules['mmengine.config.utils'].MODULE2PACKAGE.setdefault(_PACKAGE, _PACKAGE)
    original = config_module.get_installed_path
    if getattr(original, 'mono3d_plugins_scope', False):
        return

    def get_installed_path(package: str) -> str:
        return _package_dir() if package == _PACKAGE else original(package)

    get_installed_path.mono3d_plugins_scope = True
    config_module.get_installed_path = get_installed_path


class _RegisterAfterExecLoader(importlib.abc.Loader):
    """Runs mmengine's own loader, then :func:`register` on the fresh module."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        register(module)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds ``mmengine.config.config`` once, with the loader wrapped."""

    mono3d_plugins_scope = True  # marks the hook across separate executions of this file

    def find_spec(self, name, path=None, target=None):
        if name != _TARGET:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisterAfterExecLoader(spec.loader)
        return spec


def install() -> None:
    """Register now if mmengine's config module is imported, else when it gets imported."""
    if _TARGET in sys.modules:
        register(sys.modules[_TARGET])
    elif not any(getattr(f, 'mono3d_plugins_scope', False) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


def startup_hooks() -> list:
    """The ``mono3d_plugins.pth`` files in this interpreter's site-packages folders."""
    folders = list(getattr(site, 'getsitepackages', list)())
    if site.ENABLE_USER_SITE:
        folders.append(site.getusersitepackages())
    return [path for path in (os.path.join(folder, STARTUP_HOOK) for folder in folders)
            if os.path.isfile(path)]


def state():
    """``(active, reason)``: whether ``mono3d_plugins::`` paths resolve in this process."""
    config_module = sys.modules.get(_TARGET)
    if config_module is not None:
        active = (getattr(config_module.get_installed_path, 'mono3d_plugins_scope', False)
                  and sys.modules['mmengine.config.utils'].MODULE2PACKAGE.get(_PACKAGE))
    else:
        active = any(getattr(f, 'mono3d_plugins_scope', False) for f in sys.meta_path)
    hooks = startup_hooks()
    if hooks:
        how = f'the start-up hook {hooks[0]} resolves them before custom_imports runs'
    else:
        how = (f'no {STARTUP_HOOK} in site-packages: only configs parsed after '
               '`import mono3d_plugins` resolve them (reinstall the package)')
    return bool(active), f'mmengine 0.10 knows no mono3d_plugins:: config paths; {how}'


if __name__ == '_mono3d_plugins_startup':  # executed by mono3d_plugins.pth
    install()
