"""Text tables for metric logs: :func:`text_table` and the tables of
:class:`~mono3d_plugins.evaluation.CameraGroupMetric`."""
from typing import Dict, List, Sequence

from .nuscenes_matching import TP_ERROR_NAMES

__all__ = ['format_camera_group_tables', 'text_table']

#: Columns of the summary table (one row per camera group).
SUMMARY_KEYS = ('mAP', 'mATE', 'mASE', 'mAOE', 'mean_depth_err', 'mean_depth_abs_rel')
COUNT_KEYS = ('num_images', 'num_gts', 'num_preds', 'num_tp')


def text_table(header: Sequence[str], rows: List[List[str]]) -> str:
    """Right-aligned columns under a header and a dashed rule."""
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    line = lambda row: '  '.join(str(x).rjust(w) for x, w in zip(row, widths))
    return '\n'.join([line(header), '  '.join('-' * w for w in widths)] +
                     [line(r) for r in rows])


def format_camera_group_tables(metrics: Dict[str, float], groups: Sequence[str],
                               classes: Sequence[str], tp_dist_threshold: float,
                               tp_error_mode: str) -> str:
    """Summary table (one row per group) and per-class table; ``-`` marks undefined values.

    Args:
        metrics (dict[str, float]): ``'{group}/{key}'`` -> value, as
            :meth:`CameraGroupMetric.compute_metrics` returns them.
        groups (Sequence[str]): Group names, in row order.
        classes (Sequence[str]): Class names; a class gets a row in a group where
            ``'{group}/{class}_AP'`` is in ``metrics``.
        tp_dist_threshold (float): Matching threshold of the TP errors (m), for the title.
        tp_error_mode (str): ``'nuscenes'`` or ``'mean'``, for the title.

    Returns:
        str: A title line and the two tables.
    """
    def cell(key, fmt='.4f'):
        value = metrics.get(key)
        return '-' if value is None else format(value, fmt)

    summary = text_table(['group', *SUMMARY_KEYS, *COUNT_KEYS],
                     [[g] + [cell(f'{g}/{k}') for k in SUMMARY_KEYS] +
                      [cell(f'{g}/{k}', 'd') for k in COUNT_KEYS] for g in groups])
    per_class = text_table(['group', 'class', 'AP', *TP_ERROR_NAMES],
                       [[g, c] + [cell(f'{g}/{c}_{k}') for k in ('AP', *TP_ERROR_NAMES)]
                        for g in groups for c in classes if f'{g}/{c}_AP' in metrics])
    return (f'CameraGroupMetric (AP in [0, 1], errors at {tp_dist_threshold} m, '
            f'TP errors: {tp_error_mode}):\n{summary}\n{per_class}')
