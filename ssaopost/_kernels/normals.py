"""Normals reconstructed from planar depth (fallback when the EXR has no normal pass).

For each pixel the view-space position is differenced with its left/right and up/down
neighbours; on each axis the side with the smaller depth step is used, so normals stay correct
up to silhouettes instead of mixing foreground and background. Sky pixels get a zero normal.
"""

from __future__ import annotations

import math

from ._jit import parallel_kernel, prange


@parallel_kernel
def normals_from_depth(depth_view, f_px, cx, cy, out):
    """depth_view (H, W) float32 planar, +inf sky; out (H, W, 3) float32 camera-space unit normals."""
    h, w = depth_view.shape
    inf = math.inf
    for y in prange(h):
        for x in range(w):
            z = depth_view[y, x]
            if not z < inf:
                out[y, x, 0] = 0.0
                out[y, x, 1] = 0.0
                out[y, x, 2] = 0.0
                continue
            px = (x + 0.5 - cx) / f_px * z
            py = -(y + 0.5 - cy) / f_px * z
            # horizontal tangent
            best = inf
            tx0 = 0.0
            tx1 = 0.0
            tx2 = 0.0
            for s in (-1, 1):
                xn = x + s
                if xn < 0 or xn >= w:
                    continue
                zn = depth_view[y, xn]
                if not zn < inf:
                    continue
                d = abs(zn - z)
                if d < best:
                    best = d
                    qx = (xn + 0.5 - cx) / f_px * zn
                    qy = -(y + 0.5 - cy) / f_px * zn
                    tx0 = (qx - px) * s
                    tx1 = (qy - py) * s
                    tx2 = (-zn + z) * s
            best = inf
            ty0 = 0.0
            ty1 = 0.0
            ty2 = 0.0
            for s in (-1, 1):
                yn = y + s
                if yn < 0 or yn >= h:
                    continue
                zn = depth_view[yn, x]
                if not zn < inf:
                    continue
                d = abs(zn - z)
                if d < best:
                    best = d
                    qx = (x + 0.5 - cx) / f_px * zn
                    qy = -(yn + 0.5 - cy) / f_px * zn
                    # image y grows downward, view y upward: step "down" the image
                    ty0 = (qx - px) * s
                    ty1 = (qy - py) * s
                    ty2 = (-zn + z) * s
            # n = tx x (-ty): tx points right, -ty points up
            nx = tx1 * (-ty2) - tx2 * (-ty1)
            ny = tx2 * (-ty0) - tx0 * (-ty2)
            nz = tx0 * (-ty1) - tx1 * (-ty0)
            length = math.sqrt(nx * nx + ny * ny + nz * nz)
            if not (length > 0.0 and length < inf):
                # isolated pixel: face the camera
                nx = -px
                ny = -py
                nz = z
                length = math.sqrt(nx * nx + ny * ny + nz * nz)
            out[y, x, 0] = nx / length
            out[y, x, 1] = ny / length
            out[y, x, 2] = nz / length
