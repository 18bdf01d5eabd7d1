"""Normals reconstructed from planar depth (fallback when the EXR has no normal pass).

For each pixel the view-space position is differenced with its left/right and up/down
neighbours; on each axis the side with the smaller depth step is used, so normals stay correct
up to silhouettes instead of mixing foreground and background. Sky pixels get a zero normal.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import inline_kernel, kernel, row_parallel, rows_of


@inline_kernel
def _tangent(depth_view, x, y, ax, ay, px, py, z, f_px, cx, cy):
    """View-space step from pixel (x, y) to its neighbour along image axis (ax, ay) (one of
    them 1, the other 0), oriented along +axis: of the two neighbours, the one with the
    smaller depth step; (0, 0, 0) when neither is finite."""
    h, w = depth_view.shape
    best = math.inf
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for s in (-1, 1):
        xn = x + s * ax
        yn = y + s * ay
        if xn < 0 or xn >= w or yn < 0 or yn >= h:
            continue
        zn = depth_view[yn, xn]
        if not zn < math.inf:
            continue
        d = abs(zn - z)
        if d < best:
            best = d
            qx = (xn + 0.5 - cx) / f_px * zn
            qy = -(yn + 0.5 - cy) / f_px * zn
            t0 = (qx - px) * s
            t1 = (qy - py) * s
            t2 = (-zn + z) * s
    return t0, t1, t2


@kernel
def depth_normal(depth_view, x, y, f_px, cx, cy):
    """Camera-space unit normal of pixel (x, y) from its depth and its neighbours', as
    (nx, ny, nz), or (0, 0, 0) when no finite neighbour pair spans a plane. On each axis the
    neighbour with the smaller depth step is used (so silhouettes do not mix surfaces). The
    sign follows the tangents (right x up); callers orient it. The pixel must not be sky."""
    inf = math.inf
    z = depth_view[y, x]
    px = (x + 0.5 - cx) / f_px * z
    py = -(y + 0.5 - cy) / f_px * z
    tx0, tx1, tx2 = _tangent(depth_view, x, y, 1, 0, px, py, z, f_px, cx, cy)   # image +x
    ty0, ty1, ty2 = _tangent(depth_view, x, y, 0, 1, px, py, z, f_px, cx, cy)   # view -Y
    # n = tx x (-ty): tx points right, -ty points up
    nx = tx1 * (-ty2) - tx2 * (-ty1)
    ny = tx2 * (-ty0) - tx0 * (-ty2)
    nz = tx0 * (-ty1) - tx1 * (-ty0)
    length = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not (length > 0.0 and length < inf):
        return 0.0, 0.0, 0.0
    return nx / length, ny / length, nz / length


@kernel
def _depth_normal_or_facing(depth_view, x, y, f_px, cx, cy):
    """Unit normal of geometry pixel (x, y) from depth (:func:`depth_normal`), or facing the
    camera when no neighbour pair spans a plane (an isolated pixel)."""
    z = depth_view[y, x]
    nx, ny, nz = depth_normal(depth_view, x, y, f_px, cx, cy)
    if nx == 0.0 and ny == 0.0 and nz == 0.0:
        nx = -(x + 0.5 - cx) / f_px * z
        ny = (y + 0.5 - cy) / f_px * z
        nz = z
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx /= length
        ny /= length
        nz /= length
    return nx, ny, nz


@row_parallel(rows_of(0, 0))  # rows of depth_view
def normals_from_depth(y0, y1, depth_view, f_px, cx, cy, out):
    """depth_view (H, W) float32 planar, +inf sky; out (H, W, 3) float32 camera-space unit normals."""
    h, w = depth_view.shape
    inf = math.inf
    for y in range(y0, y1):
        for x in range(w):
            z = depth_view[y, x]
            if not z < inf:
                out[y, x, 0] = 0.0
                out[y, x, 1] = 0.0
                out[y, x, 2] = 0.0
                continue
            nx, ny, nz = _depth_normal_or_facing(depth_view, x, np.int64(y), f_px, cx, cy)
            out[y, x, 0] = nx
            out[y, x, 1] = ny
            out[y, x, 2] = nz


@row_parallel(rows_of(0, 0))  # rows of normals
def repair_normals(y0, y1, normals, depth_view, f_px, cx, cy, counts):
    """In place: unit camera-space normals facing the camera, zero on sky.

    normals (H, W, 3) float32; a zero, NaN or infinite vector (length < 1e-6 or not finite) on a
    geometry pixel is replaced by the depth-derived normal of :func:`normals_from_depth`; a
    normal facing away from the camera is flipped. counts (H, 2) int64 per row: repaired
    pixels, geometry pixels.
    """
    h, w = depth_view.shape
    inf = math.inf
    for y in range(y0, y1):
        vy = -(y + 0.5 - cy) / f_px
        repaired = 0
        geometry = 0
        for x in range(w):
            z = depth_view[y, x]
            if not (abs(z) < inf):      # sky (and NaN): no normal
                normals[y, x, 0] = 0.0
                normals[y, x, 1] = 0.0
                normals[y, x, 2] = 0.0
                continue
            geometry += 1
            nx = np.float64(normals[y, x, 0])
            ny = np.float64(normals[y, x, 1])
            nz = np.float64(normals[y, x, 2])
            length = math.sqrt(nx * nx + ny * ny + nz * nz)
            if not (length >= 1e-6 and length < inf):
                repaired += 1
                nx, ny, nz = _depth_normal_or_facing(depth_view, x, y, f_px, cx, cy)
            else:
                nx /= length
                ny /= length
                nz /= length
            vx = (x + 0.5 - cx) / f_px
            if nx * vx + ny * vy - nz > 0.0:
                nx = -nx
                ny = -ny
                nz = -nz
            normals[y, x, 0] = nx
            normals[y, x, 1] = ny
            normals[y, x, 2] = nz
        counts[y, 0] = repaired
        counts[y, 1] = geometry
