"""Slow, obviously-correct references for the kernels (pure Python loops over numpy)."""

from __future__ import annotations

import math

import numpy as np


def hemisphere_ao_reference(depth, normals, kernel_pts, noise, f_px, cx, cy, radius, bias):
    h, w = depth.shape
    out = np.ones((h, w), np.float64)
    for y in range(h):
        for x in range(w):
            z = float(depth[y, x])
            if not np.isfinite(z):
                continue
            p = np.array([(x + 0.5 - cx) / f_px * z, -(y + 0.5 - cy) / f_px * z, -z])
            n = normals[y, x].astype(np.float64)
            r = noise[(y % 4) * 4 + x % 4]
            t = r - n * np.dot(r, n)
            t /= np.linalg.norm(t)
            b = np.cross(n, t)
            occ = 0
            for k in kernel_pts:
                s = p + (t * k[0] + b * k[1] + n * k[2]) * radius
                if s[2] >= 0:
                    continue
                sd = -s[2]
                u = int(math.floor(s[0] * f_px / sd + cx))
                v = int(math.floor(-s[1] * f_px / sd + cy))
                scene = float(depth[min(max(v, 0), h - 1), min(max(u, 0), w - 1)])
                if np.isfinite(scene) and scene <= sd - bias and abs(z - scene) <= radius:
                    occ += 1
            out[y, x] = 1.0 - occ / len(kernel_pts)
    return out


def gather_dof_reference(color, depth, coc):
    h, w, nc = color.shape
    out = np.empty_like(color, dtype=np.float64)
    for y in range(h):
        for x in range(w):
            half = int(math.floor(abs(coc[y, x]) * 0.5 + 0.5))
            if half < 1:
                out[y, x] = color[y, x]
                continue
            acc = np.zeros(nc)
            n = 0
            for dy in range(-half, half + 1):
                for dx in range(-half, half + 1):
                    dist = math.hypot(dx, dy)

                    def blocked(ox, oy):
                        sx, sy = min(max(x + ox, 0), w - 1), min(max(y + oy, 0), h - 1)
                        return (depth[sy, sx] < depth[y, x] and abs(coc[sy, sx]) * 0.5 < dist), sx, sy

                    bad, sx, sy = blocked(dx, dy)
                    if bad:
                        bad, sx, sy = blocked(-dx, -dy)
                        if bad:
                            sx, sy = x, y
                    acc += color[sy, sx]
                    n += 1
            out[y, x] = acc / n
    return out
