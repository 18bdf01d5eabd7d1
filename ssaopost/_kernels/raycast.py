"""A small ray caster over analytic primitives, for reference scenes and their ground truth.

The scene is two flat float64 tables (built by :mod:`ssaopost.measure.scenes`):

``prims`` (n, PRIM_STRIDE), one row per primitive:
    0: kind (PLANE, SPHERE, BOX)      1: material row
    2-4: centre (plane: a point on it)
    5-7: plane: unit normal; sphere: radius in 5; box: half extents
    8-16: box rotation, local-to-world, row-major (world = R @ local + centre)
    17: bounding-sphere radius about the centre (inf for planes), for a cheap early reject

``materials`` (m, MAT_STRIDE): 0-2 albedo a, 3-5 albedo b, 6 texture kind, 7 texture scale,
8 texture parameter (mortar/grout fraction, noise contrast).

``env`` (ENV_SIZE,): 0-2 unit direction towards the sun, 3-5 sun radiance, 6-8 ambient from
above, 9-11 ambient from below, 12-14 sky zenith, 15-17 sky horizon, 18-20 below the horizon.

Every primitive is convex (a plane is a half-space boundary), so a ray leaving a surface point
into its hemisphere can never hit that primitive again: secondary rays skip their own primitive
instead of relying on a large offset. Shading is view-independent (Lambert + hemispherical
ambient + a hard sun shadow), so the thin-lens render is the exact defocus of the pinhole one.

Sampling is deterministic (:func:`~ssaopost._kernels.noise.pixel_random` from pixel coords):
AO and aperture samples are k x k jittered strata mapped through the concentric disk (AO then
lifted to the cosine-weighted hemisphere, Malley's method); sub-pixel positions follow the R2
sequence with a per-pixel Cranley-Patterson shift.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel, row_parallel, rows_of
from .noise import hash_u32, pixel_random

PLANE = 0
SPHERE = 1
BOX = 2
PRIM_STRIDE = 20

TEX_SOLID = 0
TEX_CHECKER = 1
TEX_BRICKS = 2
TEX_TILES = 3
TEX_NOISE = 4
MAT_STRIDE = 10

ENV_SIZE = 21

# A direction component this small is treated as parallel to a slab, avoiding 0 * inf = NaN.
_PARALLEL_EPS = 1e-300
# Secondary-ray origin offset along the normal, relative to the distance from the camera; the
# own-primitive skip does the real work, this only guards neighbours sharing a plane.
ORIGIN_OFFSET_REL = 1e-7
# Texture lookups are nudged this fraction of the texture scale into the surface so that a
# face lying exactly on a lattice plane (floor at z = 0) picks one cell instead of flickering.
TEX_INSET_REL = 1e-4
# R2 low-discrepancy sequence (Roberts 2018): 1/g and 1/g^2 with g the plastic number.
_R2_A1 = 0.7548776662466927
_R2_A2 = 0.5698402909980532
# Stream indices of pixel_random, kept apart so that no two uses share numbers.
_STREAM_SUBPIXEL = 1 << 20
_STREAM_AO = 2 << 20
# Below the horizon the sky fades to its ground colour over dz in [-1/SKY_GROUND_FADE, 0] (about
# 6 degrees), so the sky holds no hard edge that is not geometry.
SKY_GROUND_FADE = 10.0

_INF = math.inf


@kernel
def _frac(x):
    return x - math.floor(x)


@kernel
def concentric_disk(u, v):
    """Map the unit square to the unit disk preserving strata (Shirley and Chiu 1997)."""
    a = 2.0 * u - 1.0
    b = 2.0 * v - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0
    if abs(a) > abs(b):
        r = a
        phi = 0.25 * math.pi * (b / a)
    else:
        r = b
        phi = 0.5 * math.pi - 0.25 * math.pi * (a / b)
    return r * math.cos(phi), r * math.sin(phi)


@kernel
def _cdf_pick(cdf, u):
    """Index i with cdf[i] <= u < cdf[i + 1] (cdf non-decreasing, cdf[0] = 0, cdf[-1] = 1) and
    the position of u inside that bin, in [0, 1)."""
    lo = 0
    hi = cdf.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cdf[mid] <= u:
            lo = mid
        else:
            hi = mid
    w = cdf[lo + 1] - cdf[lo]
    f = (u - cdf[lo]) / w if w > 0.0 else 0.5
    return lo, min(max(f, 0.0), 0.999999)


@kernel
def aperture_image_point(cdf_rows, cdf_cols, u, v):
    """A point of the aperture image's square [-1, 1]^2 (camera x right, y up; image row 0 at
    the top) importance-sampled by its transmission: a row from the rows' cumulative
    distribution, a column from that row's, uniform inside the pixel."""
    n_r = cdf_rows.shape[0] - 1
    n_c = cdf_cols.shape[1] - 1
    i, fi = _cdf_pick(cdf_rows, v)
    j, fj = _cdf_pick(cdf_cols[i], u)
    x = (j + fj) / n_c * 2.0 - 1.0
    y = 1.0 - (i + fi) / n_r * 2.0
    return x, y


@kernel
def intersect(prims, k, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Ray parameter of the nearest hit of primitive ``k`` in (tmin, tmax), and a face code.

    Returns (inf, -1) on a miss. Face code: box 2*axis + (1 if +side), else 0.
    """
    kind = int(prims[k, 0])
    cx = prims[k, 2]
    cy = prims[k, 3]
    cz = prims[k, 4]
    if kind == PLANE:
        nx = prims[k, 5]
        ny = prims[k, 6]
        nz = prims[k, 7]
        den = dx * nx + dy * ny + dz * nz
        if den == 0.0:
            return _INF, -1
        t = ((cx - ox) * nx + (cy - oy) * ny + (cz - oz) * nz) / den
        if t > tmin and t < tmax:
            return t, 0
        return _INF, -1
    # bounding-sphere reject: the ray passes too far from the centre, or the sphere lies
    # entirely outside (tmin, tmax) along it
    rb = prims[k, 17]
    qx = cx - ox
    qy = cy - oy
    qz = cz - oz
    tca = qx * dx + qy * dy + qz * dz
    if tca + rb < tmin or tca - rb > tmax:
        return _INF, -1
    if qx * qx + qy * qy + qz * qz - tca * tca > rb * rb:
        return _INF, -1
    if kind == SPHERE:
        r = prims[k, 5]
        px = ox - cx
        py = oy - cy
        pz = oz - cz
        b = px * dx + py * dy + pz * dz
        c = px * px + py * py + pz * pz - r * r
        disc = b * b - c
        if disc < 0.0:
            return _INF, -1
        s = math.sqrt(disc)
        t = -b - s
        if t > tmin and t < tmax:
            return t, 0
        t = -b + s
        if t > tmin and t < tmax:
            return t, 0
        return _INF, -1
    # box: ray into the local frame (local = R^T (p - c)), then slabs
    px = ox - cx
    py = oy - cy
    pz = oz - cz
    t_near = -_INF
    t_far = _INF
    face_near = -1
    face_far = -1
    for a in range(3):
        r0 = prims[k, 8 + a]
        r1 = prims[k, 11 + a]
        r2 = prims[k, 14 + a]
        lo = px * r0 + py * r1 + pz * r2
        ld = dx * r0 + dy * r1 + dz * r2
        h = prims[k, 5 + a]
        if abs(ld) < _PARALLEL_EPS:
            if lo < -h or lo > h:
                return _INF, -1
            continue
        inv = 1.0 / ld
        t0 = (-h - lo) * inv
        t1 = (h - lo) * inv
        f0 = 2 * a              # ld > 0: enter through the -side, leave through the +side
        f1 = 2 * a + 1
        if t0 > t1:
            t0, t1 = t1, t0
            f0, f1 = f1, f0
        if t0 > t_near:
            t_near = t0
            face_near = f0
        if t1 < t_far:
            t_far = t1
            face_far = f1
        if t_near > t_far:
            return _INF, -1
    if t_near > tmin and t_near < tmax:
        return t_near, face_near
    if t_far > tmin and t_far < tmax:     # origin inside the box: the exit face
        return t_far, face_far
    return _INF, -1


@kernel
def nearest_hit(prims, ox, oy, oz, dx, dy, dz, tmax):
    """(t, primitive, face) of the nearest hit; (inf, -1, -1) when the ray escapes."""
    best_t = tmax
    best_k = -1
    best_f = -1
    for k in range(prims.shape[0]):
        t, f = intersect(prims, k, ox, oy, oz, dx, dy, dz, 0.0, best_t)
        if f >= 0:
            best_t = t
            best_k = k
            best_f = f
    if best_k < 0:
        return _INF, -1, -1
    return best_t, best_k, best_f


@kernel
def any_hit(prims, ox, oy, oz, dx, dy, dz, tmax, skip):
    """True when the ray hits any primitive other than ``skip`` at a parameter in (0, tmax)."""
    for k in range(prims.shape[0]):
        if k == skip:
            continue
        _t, f = intersect(prims, k, ox, oy, oz, dx, dy, dz, 0.0, tmax)
        if f >= 0:
            return True
    return False


@kernel
def surface_normal(prims, k, face, px, py, pz):
    """Outward unit normal of primitive ``k`` at the hit point (world space)."""
    kind = int(prims[k, 0])
    if kind == PLANE:
        return prims[k, 5], prims[k, 6], prims[k, 7]
    if kind == SPHERE:
        inv_r = 1.0 / prims[k, 5]
        return ((px - prims[k, 2]) * inv_r, (py - prims[k, 3]) * inv_r,
                (pz - prims[k, 4]) * inv_r)
    a = face // 2
    s = 1.0 if face % 2 == 1 else -1.0
    return s * prims[k, 8 + 3 * 0 + a], s * prims[k, 8 + 3 * 1 + a], s * prims[k, 8 + 3 * 2 + a]


@kernel
def _value_noise(x, y, z, seed):
    """Trilinear value noise on the integer lattice, in [0, 1)."""
    ix = math.floor(x)
    iy = math.floor(y)
    iz = math.floor(z)
    fx = x - ix
    fy = y - iy
    fz = z - iz
    fx = fx * fx * (3.0 - 2.0 * fx)
    fy = fy * fy * (3.0 - 2.0 * fy)
    fz = fz * fz * (3.0 - 2.0 * fz)
    jx = int(ix)
    jy = int(iy)
    jz = int(iz)
    acc = 0.0
    for c in range(8):
        ox = c & 1
        oy = (c >> 1) & 1
        oz = (c >> 2) & 1
        h = hash_u32((jx + ox) + hash_u32((jy + oy) + hash_u32((jz + oz) + seed))) * 2.3283064365386963e-10
        w = (fx if ox else 1.0 - fx) * (fy if oy else 1.0 - fy) * (fz if oz else 1.0 - fz)
        acc += w * h
    return acc


@kernel
def albedo_at(prims, materials, k, px, py, pz, nx, ny, nz):
    """Diffuse albedo (r, g, b) of primitive ``k`` at a world point with outward normal n."""
    m = int(prims[k, 1])
    kind_tex = int(materials[m, 6])
    ar = materials[m, 0]
    ag = materials[m, 1]
    ab = materials[m, 2]
    if kind_tex == TEX_SOLID:
        return ar, ag, ab
    br = materials[m, 3]
    bg = materials[m, 4]
    bb = materials[m, 5]
    scale = materials[m, 7]
    param = materials[m, 8]
    # texture point: nudged into the surface, in the primitive's local frame
    inset = TEX_INSET_REL * scale
    qx = px - nx * inset - prims[k, 2]
    qy = py - ny * inset - prims[k, 3]
    qz = pz - nz * inset - prims[k, 4]
    lnx = nx
    lny = ny
    lnz = nz
    if int(prims[k, 0]) == BOX:
        lx = qx * prims[k, 8] + qy * prims[k, 11] + qz * prims[k, 14]
        ly = qx * prims[k, 9] + qy * prims[k, 12] + qz * prims[k, 15]
        lz = qx * prims[k, 10] + qy * prims[k, 13] + qz * prims[k, 16]
        lnx = nx * prims[k, 8] + ny * prims[k, 11] + nz * prims[k, 14]
        lny = nx * prims[k, 9] + ny * prims[k, 12] + nz * prims[k, 15]
        lnz = nx * prims[k, 10] + ny * prims[k, 13] + nz * prims[k, 16]
        qx = lx
        qy = ly
        qz = lz
    if kind_tex == TEX_CHECKER:
        s = math.floor(qx / scale) + math.floor(qy / scale) + math.floor(qz / scale)
        if int(s) & 1:
            return br, bg, bb
        return ar, ag, ab
    if kind_tex == TEX_NOISE:
        v = 0.65 * _value_noise(qx / scale, qy / scale, qz / scale, m) \
            + 0.35 * _value_noise(4.0 * qx / scale, 4.0 * qy / scale, 4.0 * qz / scale, m + 17)
        v = min(1.0, max(0.0, 0.5 + param * (v - 0.5)))
        return ar + (br - ar) * v, ag + (bg - ag) * v, ab + (bb - ab) * v
    # bricks and tiles: 2-D coordinates in the face plane, picked by the dominant normal axis
    anx = abs(lnx)
    any_ = abs(lny)
    anz = abs(lnz)
    if anz >= anx and anz >= any_:
        u = qx
        v = qy
    elif anx >= any_:
        u = qy
        v = qz
    else:
        u = qx
        v = qz
    if kind_tex == TEX_BRICKS:
        h = 0.4 * scale
        row = math.floor(v / h)
        fv = v / h - row
        uu = u / scale + 0.5 * (int(row) & 1)
        col = math.floor(uu)
        fu = uu - col
        if fv < param or fu < param * 0.4:
            return br, bg, bb
    else:
        row = math.floor(v / scale)
        col = math.floor(u / scale)
        fv = v / scale - row
        fu = u / scale - col
        if fv < param or fu < param:
            return br, bg, bb
    g = 0.75 + 0.5 * hash_u32(int(col) + hash_u32(int(row) + m)) * 2.3283064365386963e-10
    return ar * g, ag * g, ab * g


@kernel
def sky_radiance(env, dx, dy, dz):
    """Radiance of the sky in world direction d (z up): zenith-horizon gradient, fading below."""
    if dz < 0.0:   # below the horizon: fade from the horizon colour over a few degrees
        w = min(1.0, -dz * SKY_GROUND_FADE)
        return (env[15] + (env[18] - env[15]) * w, env[16] + (env[19] - env[16]) * w,
                env[17] + (env[20] - env[17]) * w)
    w = math.sqrt(dz)
    return (env[15] + (env[12] - env[15]) * w, env[16] + (env[13] - env[16]) * w,
            env[17] + (env[14] - env[17]) * w)


@kernel
def shade(prims, materials, env, k, face, px, py, pz, dx, dy, dz, dist):
    """Outgoing radiance at a hit: albedo * (sun * cos * shadow + hemispherical ambient)."""
    nx, ny, nz = surface_normal(prims, k, face, px, py, pz)
    if nx * dx + ny * dy + nz * dz > 0.0:   # seen from behind (planes): face the viewer
        nx = -nx
        ny = -ny
        nz = -nz
    ar, ag, ab = albedo_at(prims, materials, k, px, py, pz, nx, ny, nz)
    lx = env[0]
    ly = env[1]
    lz = env[2]
    cos_l = nx * lx + ny * ly + nz * lz
    sun = 0.0
    if cos_l > 0.0:
        off = ORIGIN_OFFSET_REL * (1.0 + dist)
        if not any_hit(prims, px + nx * off, py + ny * off, pz + nz * off, lx, ly, lz, _INF, k):
            sun = cos_l
    up = 0.5 + 0.5 * nz
    er = env[3] * sun + env[9] + (env[6] - env[9]) * up
    eg = env[4] * sun + env[10] + (env[7] - env[10]) * up
    eb = env[5] * sun + env[11] + (env[8] - env[11]) * up
    return ar * er, ag * eg, ab * eb


@row_parallel(rows_of(5, 0, weight=64))  # rows of depth_view
def render_gbuffer(y0, y1, prims, cam_to_world, f_px, cx, cy, depth_view, normal_view, position_view,
                   point_world, normal_world, prim_index):
    """Pixel-centre ray per pixel: planar depth (inf = sky), camera-space normal and position,
    world point and outward (viewer-facing) normal, and the hit primitive (-1 = sky)."""
    height, width = depth_view.shape
    m = cam_to_world
    for j in range(y0, y1):
        for i in range(width):
            cdx = (i + 0.5 - cx) / f_px
            cdy = -(j + 0.5 - cy) / f_px
            inv_len = 1.0 / math.sqrt(cdx * cdx + cdy * cdy + 1.0)
            cdx *= inv_len
            cdy *= inv_len
            cdz = -inv_len
            dx = m[0, 0] * cdx + m[0, 1] * cdy + m[0, 2] * cdz
            dy = m[1, 0] * cdx + m[1, 1] * cdy + m[1, 2] * cdz
            dz = m[2, 0] * cdx + m[2, 1] * cdy + m[2, 2] * cdz
            t, k, face = nearest_hit(prims, m[0, 3], m[1, 3], m[2, 3], dx, dy, dz, _INF)
            if k < 0:
                depth_view[j, i] = _INF
                prim_index[j, i] = -1
                for c in range(3):
                    normal_view[j, i, c] = 0.0
                    position_view[j, i, c] = 0.0
                    point_world[j, i, c] = 0.0
                    normal_world[j, i, c] = 0.0
                continue
            px = m[0, 3] + t * dx
            py = m[1, 3] + t * dy
            pz = m[2, 3] + t * dz
            nx, ny, nz = surface_normal(prims, k, face, px, py, pz)
            if nx * dx + ny * dy + nz * dz > 0.0:
                nx = -nx
                ny = -ny
                nz = -nz
            prim_index[j, i] = k
            depth_view[j, i] = t * inv_len        # planar: -z_cam = t * |cdz|
            position_view[j, i, 0] = t * cdx
            position_view[j, i, 1] = t * cdy
            position_view[j, i, 2] = t * cdz
            point_world[j, i, 0] = px
            point_world[j, i, 1] = py
            point_world[j, i, 2] = pz
            normal_world[j, i, 0] = nx
            normal_world[j, i, 1] = ny
            normal_world[j, i, 2] = nz
            # camera-space normal: R^T n
            normal_view[j, i, 0] = m[0, 0] * nx + m[1, 0] * ny + m[2, 0] * nz
            normal_view[j, i, 1] = m[0, 1] * nx + m[1, 1] * ny + m[2, 1] * nz
            normal_view[j, i, 2] = m[0, 2] * nx + m[1, 2] * ny + m[2, 2] * nz


@row_parallel(rows_of(11, 0, weight=64))  # rows of out_rgb
def render_colour(y0, y1, prims, materials, env, cam_to_world, f_px, cx, cy, lens_radius,
                  focus_distance, strata, seed, out_rgb, aperture_ratio, cdf_rows, cdf_cols,
                  barrel_distance, barrel_radius):
    """Colour through a thin lens: ``strata**2`` samples per pixel, box pixel filter.

    Each sample takes a sub-pixel position (R2 + per-pixel shift) and a point of the circular
    aperture of radius ``lens_radius`` (stratified concentric disk), and aims at the point of the
    pinhole ray through that sub-pixel position on the plane z_cam = -focus_distance. With
    ``lens_radius = 0`` this is the anti-aliased pinhole render. ``aperture_ratio``: Cycles'
    anamorphic ratio, the aperture point's camera x divided by it (``camera_sample_aperture``).
    Aperture image: with ``cdf_rows`` longer than 1, aperture points are importance-sampled
    from the picture (:func:`aperture_image_point`) over the square of half-side
    ``lens_radius``. Cat's eye: with ``barrel_radius`` > 0 a second stop of that radius at
    ``barrel_distance`` in front of the aperture (on the axis) stops the rays that miss it;
    a pixel averages its rays that pass (each image point keeps its brightness, as the
    vignetting-free lens DOF does).
    """
    height, width = out_rgb.shape[0], out_rgb.shape[1]
    m = cam_to_world
    n = strata * strata
    inv_n = 1.0 / n
    for j in range(y0, y1):
        for i in range(width):
            shift_u = pixel_random(i, j, _STREAM_SUBPIXEL, seed)
            shift_v = pixel_random(i, j, _STREAM_SUBPIXEL + 1, seed)
            acc_r = 0.0
            acc_g = 0.0
            acc_b = 0.0
            passed = 0
            for s in range(n):
                su = _frac(0.5 + _R2_A1 * s + shift_u)
                sv = _frac(0.5 + _R2_A2 * s + shift_v)
                ju = pixel_random(i, j, 2 * s, seed)
                jv = pixel_random(i, j, 2 * s + 1, seed)
                if cdf_rows.shape[0] > 1:
                    lu, lv = aperture_image_point(cdf_rows, cdf_cols, ((s % strata) + ju) / strata,
                                                  ((s // strata) + jv) / strata)
                else:
                    lu, lv = concentric_disk(((s % strata) + ju) / strata,
                                             ((s // strata) + jv) / strata)
                lx = lu * lens_radius / aperture_ratio
                ly = lv * lens_radius
                # focus point of the pinhole ray (camera space), then the ray from the lens point
                fx = (i + su - cx) / f_px * focus_distance - lx
                fy = -(j + sv - cy) / f_px * focus_distance - ly
                fz = -focus_distance
                inv_len = 1.0 / math.sqrt(fx * fx + fy * fy + fz * fz)
                fx *= inv_len
                fy *= inv_len
                fz *= inv_len
                ox = m[0, 3] + m[0, 0] * lx + m[0, 1] * ly
                oy = m[1, 3] + m[1, 0] * lx + m[1, 1] * ly
                oz = m[2, 3] + m[2, 0] * lx + m[2, 1] * ly
                if barrel_radius > 0.0:
                    # the ray (camera space) where it crosses the barrel's plane
                    bx = lx + fx / -fz * barrel_distance
                    by = ly + fy / -fz * barrel_distance
                    if bx * bx + by * by > barrel_radius * barrel_radius:
                        continue
                passed += 1
                dx = m[0, 0] * fx + m[0, 1] * fy + m[0, 2] * fz
                dy = m[1, 0] * fx + m[1, 1] * fy + m[1, 2] * fz
                dz = m[2, 0] * fx + m[2, 1] * fy + m[2, 2] * fz
                t, k, face = nearest_hit(prims, ox, oy, oz, dx, dy, dz, _INF)
                if k < 0:
                    r, g, b = sky_radiance(env, dx, dy, dz)
                else:
                    r, g, b = shade(prims, materials, env, k, face, ox + t * dx, oy + t * dy,
                                    oz + t * dz, dx, dy, dz, t)
                acc_r += r
                acc_g += g
                acc_b += b
            if passed < n:
                inv_n = 1.0 / max(passed, 1)
            out_rgb[j, i, 0] = acc_r * inv_n
            out_rgb[j, i, 1] = acc_g * inv_n
            out_rgb[j, i, 2] = acc_b * inv_n
            inv_n = 1.0 / n


@row_parallel(rows_of(8, 0, weight=64))  # rows of out_ao
def ambient_occlusion(y0, y1, prims, point_world, normal_world, prim_index, eye, ao_distance, strata,
                      seed, out_ao):
    """Cosine-weighted hemisphere visibility within ``ao_distance`` at given surface points.

    ``point_world``/``normal_world`` (H, W, 3) hold points and unit normals (the side to test);
    ``prim_index`` (H, W) the primitive each lies on (skipped by its own rays), -1 for "no
    point" (AO 0, like a renderer's sky). ``strata**2`` rays per point; ``eye`` (3,) sets the
    origin offset scale. Result: fraction of rays with no hit closer than ``ao_distance``.
    """
    height, width = out_ao.shape
    n = strata * strata
    inv_n = 1.0 / n
    for j in range(y0, y1):
        for i in range(width):
            k = prim_index[j, i]
            if k < 0:
                out_ao[j, i] = 0.0
                continue
            px = point_world[j, i, 0]
            py = point_world[j, i, 1]
            pz = point_world[j, i, 2]
            nx = normal_world[j, i, 0]
            ny = normal_world[j, i, 1]
            nz = normal_world[j, i, 2]
            ex = px - eye[0]
            ey = py - eye[1]
            ez = pz - eye[2]
            off = ORIGIN_OFFSET_REL * (1.0 + math.sqrt(ex * ex + ey * ey + ez * ez))
            ox = px + nx * off
            oy = py + ny * off
            oz = pz + nz * off
            # orthonormal basis around n (Duff et al. 2017)
            sg = 1.0 if nz >= 0.0 else -1.0
            a = -1.0 / (sg + nz)
            b = nx * ny * a
            t1x = 1.0 + sg * nx * nx * a
            t1y = sg * b
            t1z = -sg * nx
            t2x = b
            t2y = sg + ny * ny * a
            t2z = -ny
            open_count = 0
            for s in range(n):
                ju = pixel_random(i, j, _STREAM_AO + 2 * s, seed)
                jv = pixel_random(i, j, _STREAM_AO + 2 * s + 1, seed)
                du, dv = concentric_disk(((s % strata) + ju) / strata,
                                         ((s // strata) + jv) / strata)
                dw = math.sqrt(max(0.0, 1.0 - du * du - dv * dv))
                dx = t1x * du + t2x * dv + nx * dw
                dy = t1y * du + t2y * dv + ny * dw
                dz = t1z * du + t2z * dv + nz * dw
                if not any_hit(prims, ox, oy, oz, dx, dy, dz, ao_distance, k):
                    open_count += 1
            out_ao[j, i] = open_count * inv_n


def empty_gbuffer(height: int, width: int):
    """Preallocated outputs of :func:`render_gbuffer`."""
    return (np.empty((height, width), np.float32), np.empty((height, width, 3), np.float32),
            np.empty((height, width, 3), np.float32), np.empty((height, width, 3), np.float64),
            np.empty((height, width, 3), np.float64), np.empty((height, width), np.int32))
