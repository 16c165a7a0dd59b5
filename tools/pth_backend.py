"""PEP 517 / 660 build backend: setuptools' own, plus ``mono3d_plugins.pth`` in every wheel.

``mono3d_plugins.pth`` (see ``mono3d_plugins/compat/config_scope.py``) must land at the top
of site-packages, for wheels and for editable installs alike. setuptools has no public
option for that: ``data_files`` are installed under the ``data`` scheme, i.e. the
environment's prefix (``.venv/``, not ``.venv/lib/python3.X/site-packages``), and an
editable wheel holds only what setuptools' editable strategy writes (overriding that
strategy means overriding ``editable_wheel._select_strategy``, a private method). So this
in-tree backend (``backend-path`` in pyproject.toml; the pattern setuptools documents as
"Dynamic build dependencies and other build_meta tweaks") passes every hook through to
``setuptools.build_meta`` and adds the file to the root of the wheel that ``build_wheel``
and ``build_editable`` return, with its ``RECORD`` line (hash format of PEP 376 / 427).
"""
import base64
import hashlib
import os
import zipfile
from pathlib import Path

from setuptools import build_meta as _setuptools

PTH = 'mono3d_plugins.pth'
SOURCE = Path(__file__).resolve().parents[1] / PTH

build_sdist = _setuptools.build_sdist
get_requires_for_build_sdist = _setuptools.get_requires_for_build_sdist
get_requires_for_build_wheel = _setuptools.get_requires_for_build_wheel
get_requires_for_build_editable = _setuptools.get_requires_for_build_editable
prepare_metadata_for_build_wheel = _setuptools.prepare_metadata_for_build_wheel
prepare_metadata_for_build_editable = _setuptools.prepare_metadata_for_build_editable


def record_line(name: str, data: bytes) -> str:
    """``name,sha256=<urlsafe base64 digest without padding>,size`` (a RECORD row)."""
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b'=').decode()
    return f'{name},sha256={digest},{len(data)}'


def add_pth(wheel_path: Path) -> None:
    """Rewrite ``wheel_path`` with ``mono3d_plugins.pth`` at its root, listed in RECORD.

    The ``.dist-info`` files stay last, ``RECORD`` very last (PEP 427's recommendation). A
    ``.pth`` already in the wheel (a stale ``build/lib`` of an older checkout) is replaced:
    the source file is the one that counts.
    """
    data = SOURCE.read_bytes()
    with zipfile.ZipFile(wheel_path) as wheel:
        entries = [(info, wheel.read(info)) for info in wheel.infolist()
                   if info.filename != PTH]
    dist_info = [(i, d) for i, d in entries if '.dist-info/' in i.filename]
    record = next((i, d) for i, d in dist_info if i.filename.endswith('.dist-info/RECORD'))
    rows = [row for row in record[1].decode().splitlines() if not row.startswith(PTH + ',')]
    rows = '\n'.join(rows + [record_line(PTH, data)]) + '\n'
    tmp = wheel_path.with_name(wheel_path.name + '.tmp')
    with zipfile.ZipFile(tmp, 'w', zipfile.ZIP_DEFLATED) as out:
        for info, content in entries:
            if '.dist-info/' not in info.filename:
                out.writestr(info, content)
        out.writestr(PTH, data)
        for info, content in dist_info:
            if info is not record[0]:
                out.writestr(info, content)
        out.writestr(record[0], rows)
    os.replace(tmp, wheel_path)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    name = _setuptools.build_wheel(wheel_directory, config_settings, metadata_directory)
    add_pth(Path(wheel_directory, name))
    return name


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    add_pth(Path(wheel_directory, name))
    return name
