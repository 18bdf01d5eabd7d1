"""The paper's SSAO (Dellson & Rolander, after learnopengl.com): a kernel of points in the
normal-oriented hemisphere, rotated per pixel by a 4x4 tiled noise vector, each point tested
against the depth buffer ("is there something between this point and the camera?").

Passes: ``hemisphere_ao`` (raw occlusion, H x W) then ``depth_aware_box_blur`` (the paper's
blur of the AO buffer, here with a depth test so it does not leak across silhouettes).
Kept faithful as the baseline, including its known artefacts: the estimate counts points
inside geometry (not the cosine-weighted visibility a ray tracer computes), samples that fall
off screen are clamped to the edge pixel (the paper's section 4.2.3), and the range check is
the paper's hard cut (section 4.2.2).
"""

from __future__ import annotations

import math

from ._jit import row_parallel, rows_of


@row_parallel(rows_of(0, 0, weight=64))  # rows of depth_view
def hemisphere_ao(y0, y1, depth_view, normal_view, kernel_tangent, noise_tangent, f_px, cx, cy,
                  radius_world, bias_world, out):
    """Raw hemisphere AO (1 = unoccluded).

    depth_view (H, W) float32, +inf sky; normal_view (H, W, 3) camera-space unit normals;
    kernel_tangent (N, 3) points in the unit tangent-space hemisphere (z >= 0);
    noise_tangent (16, 3) rotation vectors in the tangent plane (4x4 tile, row-major);
    out (H, W) float32.
    """
    h, w = depth_view.shape
    n_samples = kernel_tangent.shape[0]
    inf = math.inf
    for y in range(y0, y1):
        for x in range(w):
            z = depth_view[y, x]
            if not z < inf:
                out[y, x] = 1.0
                continue
            px = (x + 0.5 - cx) / f_px * z
            py = -(y + 0.5 - cy) / f_px * z
            pz = -z
            nx = normal_view[y, x, 0]
            ny = normal_view[y, x, 1]
            nz = normal_view[y, x, 2]
            k = (y & 3) * 4 + (x & 3)
            rx = noise_tangent[k, 0]
            ry = noise_tangent[k, 1]
            rz = noise_tangent[k, 2]
            # Gram-Schmidt: tangent from the noise vector, bitangent = n x t
            d = rx * nx + ry * ny + rz * nz
            tx = rx - nx * d
            ty = ry - ny * d
            tz = rz - nz * d
            tl = math.sqrt(tx * tx + ty * ty + tz * tz)
            if tl < 1e-6:  # noise vector parallel to the normal: pick any perpendicular
                if abs(nx) < 0.9:
                    tx, ty, tz = 0.0, -nz, ny
                else:
                    tx, ty, tz = nz, 0.0, -nx
                tl = math.sqrt(tx * tx + ty * ty + tz * tz)
            tx /= tl
            ty /= tl
            tz /= tl
            bx = ny * tz - nz * ty
            by = nz * tx - nx * tz
            bz = nx * ty - ny * tx
            occlusion = 0.0
            for s in range(n_samples):
                kx = kernel_tangent[s, 0]
                ky = kernel_tangent[s, 1]
                kz = kernel_tangent[s, 2]
                sx = px + (tx * kx + bx * ky + nx * kz) * radius_world
                sy = py + (ty * kx + by * ky + ny * kz) * radius_world
                sz = pz + (tz * kx + bz * ky + nz * kz) * radius_world
                if not sz < 0.0:
                    continue  # behind the camera plane: cannot be tested
                sdepth = -sz
                u = sx * f_px / sdepth + cx
                v = -sy * f_px / sdepth + cy
                # texture fetch with clamp-to-edge addressing, as the paper's GL sampler
                iu = int(math.floor(u))
                iv = int(math.floor(v))
                iu = min(max(iu, 0), w - 1)
                iv = min(max(iv, 0), h - 1)
                scene_depth = depth_view[iv, iu]
                if not scene_depth < inf:
                    continue
                # occluded when the stored surface is in front of the sample point
                if scene_depth <= sdepth - bias_world:
                    # range check (section 4.2.2): ignore surfaces far in front of the pixel
                    if abs(z - scene_depth) <= radius_world:
                        occlusion += 1.0
            out[y, x] = 1.0 - occlusion / n_samples


@row_parallel(rows_of(0, 0, weight=64))  # rows of ao
def depth_aware_box_blur(y0, y1, ao, depth_view, half_size, rel_depth_tolerance, out):
    """Box blur of the AO buffer over a (2*half_size)^2 window (the paper's 4x4 for 2), taking
    only neighbours whose depth is within ``rel_depth_tolerance`` of the centre's."""
    h, w = ao.shape
    inf = math.inf
    for y in range(y0, y1):
        for x in range(w):
            z = depth_view[y, x]
            if not z < inf:
                out[y, x] = 1.0
                continue
            acc = 0.0
            wsum = 0.0
            for dy in range(-half_size, half_size):
                yy = y + dy
                if yy < 0 or yy >= h:
                    continue
                for dx in range(-half_size, half_size):
                    xx = x + dx
                    if xx < 0 or xx >= w:
                        continue
                    zn = depth_view[yy, xx]
                    if abs(zn - z) <= rel_depth_tolerance * z:
                        acc += ao[yy, xx]
                        wsum += 1.0
            out[y, x] = acc / wsum if wsum > 0.0 else ao[y, x]
