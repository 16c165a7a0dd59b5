"""Locate and run mmdet3d's own ``tools/train.py`` / ``tools/test.py`` from the wheel.

The plugins are meant to be used through upstream's tools, exactly as a user
would (``python $MMDET3D/.mim/tools/train.py CFG``); the command-line helpers
and the tests run them the same way, in a subprocess.
"""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from typing import Dict, Optional, Sequence


def mmdet3d_tool(name: str) -> Path:
    """Path of ``mmdet3d/.mim/tools/<name>`` in the installed mmdet3d."""
    spec = importlib.util.find_spec('mmdet3d')
    if spec is None or not spec.submodule_search_locations:
        raise ImportError('mmdet3d is not installed: pip install "mmdet3d==1.4.0"')
    path = Path(spec.submodule_search_locations[0]) / '.mim' / 'tools' / name
    if not path.is_file():
        raise FileNotFoundError(f'{path} is missing from the mmdet3d installation')
    return path


def package_config(relative: str) -> Path:
    """Path of a config shipped in ``mono3d_plugins/.mim/configs/<relative>``."""
    path = Path(__file__).resolve().parents[1] / '.mim' / 'configs' / relative
    if not path.is_file():
        raise FileNotFoundError(f'config {relative!r} is not shipped with mono3d_plugins '
                                f'({path} does not exist)')
    return path


def run_tool(name: str, args: Sequence[str], env: Optional[Dict[str, str]] = None,
             log_file: Optional[Path] = None) -> None:
    """Run an mmdet3d tool in a subprocess with this interpreter; raise on failure.

    Output goes to the terminal and, when ``log_file`` is given, to that file.
    """
    cmd = [sys.executable, str(mmdet3d_tool(name)), *map(str, args)]
    full_env = dict(os.environ, **(env or {}))
    print('$', ' '.join(cmd), flush=True)
    with subprocess.Popen(cmd, env=full_env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True) as proc:
        log = open(log_file, 'w') if log_file else None
        try:
            for line in proc.stdout:
                sys.stdout.write(line)
                if log:
                    log.write(line)
        finally:
            if log:
                log.close()
    if proc.returncode != 0:
        raise RuntimeError(f'{name} exited with status {proc.returncode}: {" ".join(cmd)}')
