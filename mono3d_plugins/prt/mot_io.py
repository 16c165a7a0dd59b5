"""MOTChallenge text rows: loading, id renumbering, and the local MOT15 / SORT anchor data.

Rows are ``frame, id, x, y, w, h, score, ...`` (``det.txt`` has id -1). The anchor folder
``shared/mot15_sort/<sequence>/{det.txt, reference_tracks.txt}`` holds MOT15 public detections
and the reference SORT's tracks for them (CC BY-NC-SA data, outside the project: tests and
benchmarks skip when it is absent).
"""
import os
from pathlib import Path
from typing import Optional

import numpy as np

__all__ = ['MOT15_SORT_ENV', 'MOT15_SORT_SEQUENCES', 'find_mot15_sort', 'load_mot_rows',
           'renumber_ids']

MOT15_SORT_ENV = 'MONO3D_MOT15_SORT'
MOT15_SORT_SEQUENCES = ('KITTI-13', 'TUD-Campus')


def find_mot15_sort() -> Optional[Path]:
    """``$MONO3D_MOT15_SORT``, else ``shared/mot15_sort`` beside the current directory, this
    package or any of their parents; None if absent."""
    env = os.environ.get(MOT15_SORT_ENV)
    if env:
        return Path(env) if Path(env).is_dir() else None
    for start in (Path.cwd().resolve(), Path(__file__).resolve().parent):
        for parent in (start, *start.parents):
            candidate = parent / 'shared' / 'mot15_sort'
            if candidate.is_dir():
                return candidate
    return None


def load_mot_rows(path: os.PathLike) -> np.ndarray:
    """A MOTChallenge text file as (K, C) float64 rows (comma separated)."""
    return np.loadtxt(path, delimiter=',', ndmin=2)


def renumber_ids(rows: np.ndarray) -> np.ndarray:
    """Rows sorted by (frame, id) with ids renumbered 1, 2, ... by first appearance.

    Within a frame, new ids are numbered in the order of their original values, so two
    trackers that number tracks in the same creation order give identical rows.
    """
    rows = np.asarray(rows, dtype=np.float64)
    rows = rows[np.lexsort((rows[:, 1], rows[:, 0]))]
    values, first = np.unique(rows[:, 1], return_index=True)
    rank = np.empty(len(values), dtype=np.int64)
    rank[np.argsort(first, kind='stable')] = np.arange(1, len(values) + 1)
    out = rows.copy()
    out[:, 1] = rank[np.searchsorted(values, rows[:, 1])]
    return out[np.lexsort((out[:, 1], out[:, 0]))]
