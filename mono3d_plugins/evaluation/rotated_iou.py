"""Rotated (BEV) box overlaps on the CPU, a drop-in for upstream ``rotate_iou_gpu_eval``.

Upstream KITTI evaluation (``mmdet3d.evaluation.functional.kitti_utils``) computes BEV and
3D overlaps with ``rotate_iou.rotate_iou_gpu_eval``, a ``numba.cuda`` kernel that cannot run
without a CUDA driver. :func:`rotate_iou_cpu_eval` returns the same numbers on the CPU: to
float32 rounding for boxes in general position, and the exact geometric value where edges
coincide, where the float32 kernel can drop intersection vertices (e.g. ``IoU(b, b)`` < 1; see
:mod:`mono3d_plugins.compat.kitti_rotated_iou`).

Geometry
--------
A box is ``(x, y, w, h, angle)``: centre ``(x, y)``, extent ``w`` along its local x axis and
``h`` along its local y axis, rotated *clockwise* by ``angle`` (KITTI's camera frame seen from
above: BEV boxes are ``(x, z, l, w, rotation_y)``). A local point ``(u, v)`` lies at

    X = cos(angle) * u + sin(angle) * v + x
    Y = -sin(angle) * u + cos(angle) * v + y,

exactly the corner construction of upstream ``rbbox_to_corners``; the inverse map is
``u = c (X - x) - s (Y - y)``, ``v = s (X - x) + c (Y - y)``.

The intersection of two boxes A and B is computed in B's local frame, where B is the
axis-aligned rectangle ``|u| <= |w_B| / 2, |v| <= |h_B| / 2``: the four corners of A are mapped
there and the quadrilateral is clipped against B's four half-planes (Sutherland-Hodgman; each
clip of a convex polygon adds at most one vertex, so the result has at most 8). Its area is the
shoelace formula ``|sum_i (u_i v_{i+1} - u_{i+1} v_i)| / 2``. Pairs whose centres are farther
apart than the sum of the two half-diagonals are skipped (zero intersection). Everything is
float64 (inputs are not rounded to float32 first, unlike upstream) and compiled with numba
(``njit``, cached on disk; rows spread over threads with ``prange`` for large inputs); the
result is float32, as upstream's.

Criterion (as upstream; ``iou[n, k]`` pairs ``boxes[n]`` with ``query_boxes[k]``)
---------------------------------------------------------------------------------
* ``-1``: ``inter / (area(query_boxes[k]) + area(boxes[n]) - inter)`` (IoU);
* ``0``: ``inter / area(query_boxes[k])``;
* ``1``: ``inter / area(boxes[n])``;
* any other value (upstream's ``d3_box_overlap`` passes ``2``): the intersection area itself.

The areas are ``w * h`` as given, and a zero denominator yields ``nan``/``inf`` like the CUDA
kernel (numba's numpy error model), not an exception. Note that upstream's
``image_box_overlap`` and ``d3_box_overlap_kernel`` divide by the *first* argument's area for
criterion 0 while the rotated kernel divides by the *query* box's: this module follows the
rotated kernel it replaces.
"""
import math

import numba
import numpy as np

__all__ = ['rotate_iou_cpu_eval']

# Capacity of the clipping buffers. Exactly, each clip of a convex polygon adds at most one
# vertex (4 -> 8). Whatever rounding does, a clip outputs the inside vertices plus one point per
# crossing edge, and crossings <= 2 * min(inside, outside), so at most floor(1.5 * input)
# vertices: 4 -> 6 -> 9 -> 13 -> 19.
_MAX_VERTICES = 19
# Pairs from which rows are spread over threads: below, waking the thread pool costs more than
# it saves (KITTI's evaluation calls this per frame group, with a few dozen boxes).
_PARALLEL_MIN_PAIRS = 1 << 16


@numba.njit(cache=True, error_model='numpy')
def _clip(src_u, src_v, num, nu, nv, limit, dst_u, dst_v):
    """Clip a polygon to the half-plane ``nu * u + nv * v <= limit`` (Sutherland-Hodgman).

    Args:
        src_u, src_v (np.ndarray): ``(_MAX_VERTICES,)`` vertex coordinates; the first
            ``num`` are the polygon, in order.
        num (int): Number of vertices of the input polygon.
        nu, nv, limit (float): The half-plane.
        dst_u, dst_v (np.ndarray): ``(_MAX_VERTICES,)`` output buffers.

    Returns:
        int: Number of vertices written to ``dst_u, dst_v`` (0 if the polygon is outside).
    """
    out = 0
    if num == 0:
        return out
    pu = src_u[num - 1]
    pv = src_v[num - 1]
    dp = nu * pu + nv * pv - limit
    for i in range(num):
        qu = src_u[i]
        qv = src_v[i]
        dq = nu * qu + nv * qv - limit
        if (dp <= 0.0) != (dq <= 0.0):
            # The edge p -> q crosses the line; dp != dq here, so t is finite.
            t = dp / (dp - dq)
            dst_u[out] = pu + t * (qu - pu)
            dst_v[out] = pv + t * (qv - pv)
            out += 1
        if dq <= 0.0:
            dst_u[out] = qu
            dst_v[out] = qv
            out += 1
        pu = qu
        pv = qv
        dp = dq
    return out


@numba.njit(cache=True, error_model='numpy')
def _intersection_area(dx, dy, wa, ha, ca, sa, wb, hb, cb, sb, buf_u, buf_v, tmp_u, tmp_v):
    """Area of the intersection of two rotated boxes A and B.

    Args:
        dx, dy (float): Centre of A minus centre of B.
        wa, ha, ca, sa (float): Width, height, cos(angle), sin(angle) of A.
        wb, hb, cb, sb (float): The same for B.
        buf_u, buf_v, tmp_u, tmp_v (np.ndarray): ``(_MAX_VERTICES,)`` float64 scratch.

    Returns:
        float: The intersection area (>= 0).
    """
    half_wa = 0.5 * wa
    half_ha = 0.5 * ha
    # Corners of A in the upstream order, (-w, -h), (-w, +h), (+w, +h), (+w, -h) halves, mapped
    # to the world (relative to B's centre) and then into B's local frame.
    for i in range(4):
        lu = half_wa if i >= 2 else -half_wa
        lv = half_ha if i == 1 or i == 2 else -half_ha
        wx = ca * lu + sa * lv + dx
        wy = -sa * lu + ca * lv + dy
        buf_u[i] = cb * wx - sb * wy
        buf_v[i] = sb * wx + cb * wy

    half_wb = 0.5 * abs(wb)
    half_hb = 0.5 * abs(hb)
    num = _clip(buf_u, buf_v, 4, 1.0, 0.0, half_wb, tmp_u, tmp_v)
    num = _clip(tmp_u, tmp_v, num, -1.0, 0.0, half_wb, buf_u, buf_v)
    num = _clip(buf_u, buf_v, num, 0.0, 1.0, half_hb, tmp_u, tmp_v)
    num = _clip(tmp_u, tmp_v, num, 0.0, -1.0, half_hb, buf_u, buf_v)

    twice_area = 0.0
    for i in range(num):
        j = i + 1 if i + 1 < num else 0
        twice_area += buf_u[i] * buf_v[j] - buf_u[j] * buf_v[i]
    return 0.5 * abs(twice_area)


@numba.njit(cache=True, error_model='numpy')
def _overlap_row(n, boxes, query_boxes, q_cos, q_sin, q_area, q_reach, criterion, out):
    """Fill row ``out[n]``: the criterion-``criterion`` overlaps of boxes[n] with every query.

    Args:
        n (int): Row (index into ``boxes``).
        boxes (np.ndarray): ``(N, 5)`` float64.
        query_boxes (np.ndarray): ``(K, 5)`` float64.
        q_cos, q_sin, q_area, q_reach (np.ndarray): ``(K,)`` cos / sin of the query angles,
            query areas ``w * h`` and half-diagonals.
        criterion (int): See the module docstring.
        out (np.ndarray): ``(N, K)`` float64, row ``n`` written in place.
    """
    buf_u = np.empty(_MAX_VERTICES)
    buf_v = np.empty(_MAX_VERTICES)
    tmp_u = np.empty(_MAX_VERTICES)
    tmp_v = np.empty(_MAX_VERTICES)
    bx, by, bw, bh = boxes[n, 0], boxes[n, 1], boxes[n, 2], boxes[n, 3]
    b_cos = math.cos(boxes[n, 4])
    b_sin = math.sin(boxes[n, 4])
    b_area = bw * bh
    b_reach = 0.5 * math.sqrt(bw * bw + bh * bh)
    for k in range(query_boxes.shape[0]):
        dx = query_boxes[k, 0] - bx
        dy = query_boxes[k, 1] - by
        reach = q_reach[k] + b_reach
        # Farther apart than the sum of the half-diagonals: no intersection.
        inter = 0.0
        if dx * dx + dy * dy <= reach * reach:
            inter = _intersection_area(dx, dy, query_boxes[k, 2], query_boxes[k, 3], q_cos[k],
                                       q_sin[k], bw, bh, b_cos, b_sin, buf_u, buf_v, tmp_u, tmp_v)
        if criterion == -1:
            out[n, k] = inter / (q_area[k] + b_area - inter)
        elif criterion == 0:
            out[n, k] = inter / q_area[k]
        elif criterion == 1:
            out[n, k] = inter / b_area
        else:
            out[n, k] = inter


@numba.njit(cache=True, error_model='numpy')
def _overlaps_serial(boxes, query_boxes, q_cos, q_sin, q_area, q_reach, criterion, out):
    """All rows of ``out`` (arguments as :func:`_overlap_row`), one thread."""
    for n in range(boxes.shape[0]):
        _overlap_row(n, boxes, query_boxes, q_cos, q_sin, q_area, q_reach, criterion, out)


@numba.njit(parallel=True, cache=True, error_model='numpy')
def _overlaps_parallel(boxes, query_boxes, q_cos, q_sin, q_area, q_reach, criterion, out):
    """All rows of ``out`` (arguments as :func:`_overlap_row`), rows spread over threads."""
    for n in numba.prange(boxes.shape[0]):
        _overlap_row(n, boxes, query_boxes, q_cos, q_sin, q_area, q_reach, criterion, out)


def rotate_iou_cpu_eval(boxes, query_boxes, criterion=-1):
    """Overlaps of rotated BEV boxes on the CPU, same semantics as ``rotate_iou_gpu_eval``.

    Args:
        boxes (np.ndarray | array-like): ``(N, 5)`` boxes ``(x, y, w, h, angle)``, the angle
            clockwise when positive (see the module docstring).
        query_boxes (np.ndarray | array-like): ``(K, 5)`` boxes, same format.
        criterion (int): ``-1`` IoU, ``0`` intersection over the query box's area, ``1``
            intersection over the box's area, anything else the intersection area itself.
            Defaults to -1.

    Returns:
        np.ndarray: ``(N, K)`` float32 (upstream's output dtype; computed in float64), entry
        ``[n, k]`` relating ``boxes[n]`` and ``query_boxes[k]``. All zeros if N or K is 0.

    Raises:
        ValueError: If an input is not of shape ``(M, 5)``.
    """
    boxes = np.ascontiguousarray(boxes, dtype=np.float64)
    query_boxes = np.ascontiguousarray(query_boxes, dtype=np.float64)
    for name, array in (('boxes', boxes), ('query_boxes', query_boxes)):
        if array.ndim != 2 or array.shape[1] != 5:
            raise ValueError(f'rotate_iou_cpu_eval: {name} must have shape (M, 5) '
                             f'(x, y, w, h, angle), got {array.shape}')
    out = np.zeros((boxes.shape[0], query_boxes.shape[0]), dtype=np.float64)
    if out.size:
        query_terms = (np.cos(query_boxes[:, 4]), np.sin(query_boxes[:, 4]),
                       query_boxes[:, 2] * query_boxes[:, 3],
                       0.5 * np.hypot(query_boxes[:, 2], query_boxes[:, 3]))
        run = _overlaps_parallel if out.size >= _PARALLEL_MIN_PAIRS else _overlaps_serial
        run(boxes, query_boxes, *query_terms, int(criterion), out)
    return out.astype(np.float32)
