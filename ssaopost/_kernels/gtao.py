"""Horizon-based ambient occlusion (GTAO family) with a cosine-weighted visibility bitmask.

References: Jimenez et al. 2016, "Practical Real-Time Strategies for Accurate Indirect
Occlusion" (slices through the view vector, closed-form cosine-weighted visible arc weighted by
the projected normal); Therrien et al. 2023, "Screen Space Indirect Lighting with Visibility
Bitmask" (each depth sample is a slab of finite thickness; sectors of the slice are marked
occluded in a bitmask instead of keeping one horizon per side). Intel's XeGTAO was read for
ideas; this is our own formulation.

Target quantity (the Cycles AO pass): ``AO(P) = 1/pi * integral over the normal hemisphere of
V(w) (n . w) dw`` where V(w) = 1 when the ray from P along w hits nothing within the AO distance
R (hard cut-off).

Passes (each a row kernel: a band of rows writes only its own rows, bands run in parallel):

1. :func:`ssaopost._kernels.normals.repair_normals` (the pipeline's normal repair) - (H, W, 3)
   camera-space unit normals facing the camera: the given normal where it is a finite non-zero
   vector, else one rebuilt from depth using, per axis, the neighbour with the smaller depth
   difference (so silhouettes do not bend the normal).
2. :func:`build_min_pyramid` - for levels 1..L, the flat index of the nearest-to-camera pixel
   of each 2^l x 2^l block. Far samples read a level so sparse steps still see thin occluders;
   because the level stores the *index* of a real pixel, the sample's position is exact (a
   min-depth value put at the wrong pixel would lift planes into self-occlusion).
3. :func:`thickness_map` - per-pixel slab depth: the thickness T, limited near curved
   silhouettes to 2 r |n . u| (the depth of a convex body of curvature radius r along the ray).
4. :func:`gtao_main` - on the grid of every ``div``-th pixel, ``slices`` slice directions
   (rotated by per-pixel noise), on each side ``steps`` samples out to the screen-space search
   radius. Each sample is a slab from its surface point back along its view ray (depth extent
   from the thickness map); the part of the slab inside the sphere of radius R around P (exact
   hard cut-off) subtends an arc of the slice. The arc is mapped through the slice's
   cosine-weighted CDF (closed form, one fast acos per end) to [0, 1] and marks bits whose
   centres it covers, so every bit carries equal cosine-weighted measure and a sliver at the
   horizon marks nothing (no acne). Consecutive samples of a side whose depths differ by less
   than T are joined by the segment between them; with ``plane_join``, at a larger jump to a
   nearer sample, that sample's tangent plane is continued back to the previous sample's view
   ray when the continuation stays hidden behind it (once per side). Slice visibility is weighted by the slice's
   measure |n_proj| (cos g + g sin g) in a ratio estimator (unoccluded gives exactly 1). A side
   whose search leaves the array continues the last surface seen along its tangent plane to the
   end of the search; a side that saw no surface marks the directions whose end point P + R w
   projects past the border as unknown (directions already seen blocked stay known). Unknown
   directions are left out of numerator and denominator, or with ``slice_prior`` given the
   visibility of the known part of their own slice. (A "down" prior - free directions of an
   extended side pointing to camera -Y count as partly blocked - was measured and dropped: see
   ``ssaopost.ao.gtao``.)
   With ``planes`` (rows a, b, c, d: ``ssaopost.ao.gtao.bounding_planes``), each plane's chord
   within R in the slice is marked too, for P above it (:func:`_bounding_plane_bits`): a ground
   or wall continues off screen and behind objects.
   With ``conf_out`` the same pass also measures the confidence (see CONF_GUESS_SCALE; a
   separately compiled variant, :func:`_make_pixel`).
5. :func:`denoise` on the grid, then :func:`upsample` (joint bilateral, 2x2 taps) when div > 1.

Departure: the old midpoint test for arcs wrapping behind P is replaced by "the two ends are
more than pi apart" (a straight segment subtends less than pi; exact for in-plane points).

Inputs: planar depth (H, W) float32, +inf = sky; normals (H, W, 3) float32; plain scalars.
Output: AO (H, W) float32 in [0, 1], sky = 1; optional bent normals (H, W, 3).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ._jit import borrowed, inline_kernel, kernel, row_parallel, rows_of
from .noise import interleaved_gradient, pixel_random

#: Sectors per slice. 32 keeps the mask in one machine word with plain int64 arithmetic; the
#: per-slice quantisation (1/32 of the slice measure, unbiased with the centre rule) is far
#: below the slice-count noise and is averaged by the jitter and the denoiser.
NBITS = 32

#: Arcs and segments closer than this (radians) to the tangent plane are ignored. Depth noise
#: (float32, half float) and depth-derived normals tilt planes by up to ~0.02 rad; ignoring
#: everything below 0.05 rad elevation costs at most sin^2(0.05) = 0.25 % of AO, because the
#: cosine weight vanishes at the horizon.
HORIZON_BIAS_RAD = 0.05
_HORIZON_BIAS2 = HORIZON_BIAS_RAD * HORIZON_BIAS_RAD

#: Search radius: an occluder within R of P can sit nearer the camera than P and then project
#: further out than R f / Z. We search out to R f / (Z - R) but never assume Z - R below this
#: fraction of Z (points that close to the camera are rare and the search would explode).
NEAR_DEPTH_FRACTION = 0.4

#: A step reads pyramid level l when the spacing between steps is at least MIP_SPACING_PX 2^l:
#: a level's representative pixel can sit up to 2^l px off the slice line, so only sparse
#: steps (where the full-res read would skip whole occluders) use it.
MIP_SPACING_PX = 4.0

#: Neighbours whose depth differs by more than this fraction belong to another surface (for the
#: curvature estimate of :func:`thickness_map`).
SURFACE_JUMP_REL = 0.05

#: Heights above the tangent plane below this fraction of the depth are noise, not occluders:
#: twice the half-float rounding step (2^-11 relative) so half-float depth buffers stay clean.
DEPTH_NOISE_REL = 1.0e-3

_HALF_PI = 0.5 * math.pi

#: Tangent-plane continuations tried per side (the nearest depth jumps; each reads a normal)
PLANE_JOINS_PER_SIDE = 1

#: Two consecutive samples of a side are joined by the depth-buffer surface between them when
#: their depths differ by at most the larger of their slab depths (thickness_map: T, thinner
#: near curved silhouettes and on bumpy normals) and JOIN_MIN_DEPTH * T. Joining every pair
#: under T closed the open space below an overhang (a chin over a bump-mapped ground seen
#: under it); see ssaopost.ao.gtao (the join rule) for the measurement.
JOIN_MIN_DEPTH = 0.5

#: Confidence = 1 - CONF_GUESS_SCALE g (clamped to [0, 1]), g the weighted fraction of the
#: hemisphere measure whose visibility rests on a guess: directions found free whose ray passes
#: behind a sample's slab (space no view has seen; weight CONF_HIDDEN_WEIGHT), directions
#: blocked only by an assumed slab thickness, a continued tangent plane or a bounding plane,
#: not by the visible surface between samples (CONF_ASSUMED_WEIGHT), and off-screen directions
#: given the slice prior's visibility v (weight 2 v (1 - v): an extrapolated partial occlusion
#: is the doubtful case, a slice seen all free or all blocked much less so); counting every
#: off-screen direction as a guess made the confidence anti-informative (the slice prior is
#: mostly right). The scale 0.7 (conf >= 0.9 where under 1/7 of the measure is guessed) is
#: chosen over all 16 scenes pooled, the nine Cycles refscenes and the seven generated ones
#: (``benchmarks/ao_accuracy.py`` on each folder; docs/ao-accuracy.md): mean absolute AO error
#: on conf < 0.5 5.6 times that on conf >= 0.9, 74 % of the scored pixels at conf >= 0.9
#: (refscenes alone 5.6 and 79 %). At 1.0 the pooled share was 67 %: the generated scenes'
#: guesses (a fence's bar thickness, a ground continued behind columns) are mostly right, so
#: there the error does not grow as the confidence falls at any scale.
CONF_GUESS_SCALE = 0.7
CONF_HIDDEN_WEIGHT = 1.0
CONF_ASSUMED_WEIGHT = 0.5


@inline_kernel
def view_point(sx, sy, z, cx, cy, f_px):
    """The view-space point at planar depth z seen through screen point (sx, sy) (pixels, +y
    down; pixel (x, y)'s centre is (x + 0.5, y + 0.5)): the camera at the origin looking down
    -z, +y up, focal length f_px and principal point (cx, cy) in pixels. At z = 1 it is the
    view ray (rx, ry, -1) through that point."""
    return (sx - cx) / f_px * z, -(sy - cy) / f_px * z, -z


@kernel
def _popcount32(v):
    v = v - ((v >> 1) & 0x55555555)
    v = (v & 0x33333333) + ((v >> 2) & 0x33333333)
    v = (v + (v >> 4)) & 0x0F0F0F0F
    return ((v * 0x01010101) & 0xFFFFFFFF) >> 24


@row_parallel(rows_of(1, 0, weight=4))  # rows of out_index (4 depths each)
def _pyramid_level_from_depth(y0, y1, depth_view, out_index):
    """Level 1: per 2x2 block, the flat index of the pixel nearest the camera (-1: all sky)."""
    h, w = depth_view.shape
    hl, wl = out_index.shape
    for by in range(y0, y1):
        for bx in range(wl):
            best = np.inf
            best_i = -1
            for yy in range(2 * by, min(2 * by + 2, h)):
                for xx in range(2 * bx, min(2 * bx + 2, w)):
                    z = depth_view[yy, xx]
                    if z < best:
                        best = z
                        best_i = yy * w + xx
            out_index[by, bx] = best_i


@row_parallel(rows_of(2, 0, weight=4))  # rows of out_index (4 entries each)
def _pyramid_level_from_level(y0, y1, depth_view, prev_index, out_index):
    h, w = depth_view.shape
    hp, wp = prev_index.shape
    hl, wl = out_index.shape
    for by in range(y0, y1):
        for bx in range(wl):
            best = np.inf
            best_i = -1
            for yy in range(2 * by, min(2 * by + 2, hp)):
                for xx in range(2 * bx, min(2 * bx + 2, wp)):
                    i = prev_index[yy, xx]
                    if i >= 0:
                        z = depth_view[i // w, i % w]
                        if z < best:
                            best = z
                            best_i = i
            out_index[by, bx] = best_i


def build_min_pyramid(depth_view, n_levels):
    """Levels 1..L as a list of int32 arrays (ceil(H/2^l), ceil(W/2^l)): per block, the flat
    index of its nearest-to-camera pixel (-1: all sky)."""
    h, w = depth_view.shape
    levels = []
    if n_levels <= 0:
        return levels
    level = np.empty(((h + 1) // 2, (w + 1) // 2), np.int32)
    _pyramid_level_from_depth(depth_view, level)
    levels.append(level)
    for _lv in range(1, n_levels):
        hp, wp = level.shape
        level = np.empty(((hp + 1) // 2, (wp + 1) // 2), np.int32)
        _pyramid_level_from_level(depth_view, levels[-1], level)
        levels.append(level)
    return levels


@kernel
def _slice_cdf(theta, gamma, cg, sg, f_mid):
    """Cosine-weighted measure of the slice from its lower limit (gamma - pi/2) up to angle theta.

    theta and gamma are signed angles from the view vector in the slice plane; the density is
    cos(theta - gamma) |sin theta| (the |sin| is the slice parametrisation's Jacobian). With
    a = theta - gamma the antiderivative of cos(a) sin(a + gamma) is
    G(a) = -cos(2a + gamma) / 4 + a sin(gamma) / 2; the sign of sin flips at theta = 0.
    """
    a = theta - gamma
    if a <= -_HALF_PI:
        return 0.0
    if a > _HALF_PI:
        a = _HALF_PI
    g_a = -math.cos(2.0 * a + gamma) * 0.25 + 0.5 * a * sg
    if theta < 0.0:
        g_lo = 0.25 * cg - 0.25 * math.pi * sg          # G(-pi/2)
        return g_lo - g_a
    g_mid = -0.25 * cg - 0.5 * gamma * sg               # G(-gamma)
    return f_mid + g_a - g_mid


@kernel
def _inverse_cdf(u_target, gamma, cg, sg, f_mid):
    """theta with _slice_cdf(theta) = u_target (bisection; only for the bent-normal debug)."""
    lo = gamma - _HALF_PI
    hi = gamma + _HALF_PI
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if _slice_cdf(mid, gamma, cg, sg, f_mid) < u_target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)




@kernel
def fast_acos(x):
    """acos to within 7e-5 rad (Abramowitz & Stegun 4.4.45); x is clamped to [-1, 1]."""
    ax = abs(x)
    if ax > 1.0:
        ax = 1.0
    r = math.sqrt(1.0 - ax) * (1.5707288 + ax * (-0.2121144 + ax * (0.0742610 - 0.0187293 * ax)))
    if x < 0.0:
        return math.pi - r
    return r


@kernel
def _u_of(a, c, cdf):
    """Normalised cosine-weighted slice measure below the direction a = theta - gamma, cos a = c
    (cdf: the slice's constants, :func:`_slice_basis`).

    Closed form of :func:`_slice_cdf` without trigonometric calls: cos(2a + gamma) is expanded in
    cos a and sin a. Directions within HORIZON_BIAS_RAD of the tangent plane map to 0 or 1.
    """
    gamma, sg, cg, f_mid, g_lo, g_mid, inv_total = cdf
    lim = _HALF_PI - HORIZON_BIAS_RAD
    if a <= -lim:
        return 0.0
    if a >= lim:
        return 1.0
    s = math.sqrt(max(1.0 - c * c, 0.0))
    if a < 0.0:
        s = -s
    cos2 = (2.0 * c * c - 1.0) * cg - 2.0 * s * c * sg
    g_a = -0.25 * cos2 + 0.5 * a * sg
    if gamma + a < 0.0:
        return (g_lo - g_a) * inv_total
    return (f_mid + g_a - g_mid) * inv_total


@kernel
def _mark_u(mask, u0, u1):
    """Set the bits whose centres lie in [u0, u1]."""
    k0 = int(math.ceil(u0 * NBITS - 0.5))
    k1 = int(math.floor(u1 * NBITS - 0.5))
    if k0 < 0:
        k0 = 0
    if k1 > NBITS - 1:
        k1 = NBITS - 1
    if k1 >= k0:
        mask |= ((1 << (k1 + 1)) - 1) ^ ((1 << k0) - 1)
    return mask


@kernel
def _mark_segment(mask, a, b, ha, hb, r2, min_height, frame, cdf):
    """Mark the arc subtended from P by the part of segment A..B (offsets from P) within R.

    Each end's slice angle keeps its true elevation over P's 3D tangent plane (samples sit up to
    half a pixel, or a pyramid block, off the slice plane; projecting them orthogonally would lift
    points of the tangent plane above the horizon): a = +-acos((n . e / |e|) / |n_proj|), on the
    side given by e . W, W the slice direction at gamma + pi/2. A straight segment subtends less
    than pi, so when the two ends are more than pi apart the arc wraps round behind P.

    ha, hb: the ends' heights over the tangent plane (A . n, B . n). The caller skips segments
    with both at or below ``min_height`` (no square root needed to reject them, and most
    samples of flat ground make no call). frame (n, W, 1 / |n_proj|) and cdf: the slice's
    (:func:`_slice_basis`).
    """
    ax_, ay_, az_ = a
    bx_, by_, bz_ = b
    nx, ny, nz, wx, wy, wz, inv_pn = frame
    la2 = ax_ * ax_ + ay_ * ay_ + az_ * az_
    lb2 = bx_ * bx_ + by_ * by_ + bz_ * bz_
    # (squared: min_height > 0, so h <= HORIZON_BIAS_RAD |e| is h <= min_height or
    # h^2 <= HORIZON_BIAS_RAD^2 |e|^2; most calls end here or at the sphere, without a root)
    if ((ha <= min_height or ha * ha <= _HORIZON_BIAS2 * la2)
            and (hb <= min_height or hb * hb <= _HORIZON_BIAS2 * lb2)):
        return mask
    dx = bx_ - ax_
    dy = by_ - ay_
    dz = bz_ - az_
    dd = dx * dx + dy * dy + dz * dz
    if not (dd > 0.0):
        return mask
    # clip s in [0, 1] to |A + s D| <= R (hard cut-off)
    b = (ax_ * dx + ay_ * dy + az_ * dz) / dd
    c = (la2 - r2) / dd
    disc = b * b - c
    if disc <= 0.0:
        return mask
    sq = math.sqrt(disc)
    s0 = max(-b - sq, 0.0)
    s1 = min(-b + sq, 1.0)
    if s1 <= s0:
        return mask
    # end 0
    ex = ax_ + s0 * dx
    ey = ay_ + s0 * dy
    ez = az_ + s0 * dz
    el = math.sqrt(la2) if s0 == 0.0 else math.sqrt(ex * ex + ey * ey + ez * ez)
    c0 = (ex * nx + ey * ny + ez * nz) / el * inv_pn
    c0 = min(max(c0, -1.0), 1.0)
    a0 = fast_acos(c0)
    if ex * wx + ey * wy + ez * wz < 0.0:
        a0 = -a0
    # end 1
    ex = ax_ + s1 * dx
    ey = ay_ + s1 * dy
    ez = az_ + s1 * dz
    el = math.sqrt(lb2) if s1 == 1.0 else math.sqrt(ex * ex + ey * ey + ez * ez)
    c1 = (ex * nx + ey * ny + ez * nz) / el * inv_pn
    c1 = min(max(c1, -1.0), 1.0)
    a1 = fast_acos(c1)
    if ex * wx + ey * wy + ez * wz < 0.0:
        a1 = -a1
    if a1 < a0:
        a0, a1 = a1, a0
        c0, c1 = c1, c0
    u0 = _u_of(a0, c0, cdf)
    u1 = _u_of(a1, c1, cdf)
    if a1 - a0 > math.pi:
        mask = _mark_u(mask, u1, 1.0)
        mask = _mark_u(mask, 0.0, u0)
    else:
        mask = _mark_u(mask, u0, u1)
    return mask


@kernel
def _mark_angles(mask, a_lo, a_hi, cdf):
    """Set the bits of the directions a_lo..a_hi (a = theta - gamma, radians, a_hi - a_lo < 2 pi)."""
    while a_lo >= math.pi:
        a_lo -= 2.0 * math.pi
        a_hi -= 2.0 * math.pi
    while a_lo < -math.pi:
        a_lo += 2.0 * math.pi
        a_hi += 2.0 * math.pi
    if a_hi > math.pi:
        a_w = a_hi - 2.0 * math.pi
        mask = _mark_u(mask, 0.0, _u_of(a_w, math.cos(a_w), cdf))
        a_hi = math.pi
    u0 = _u_of(a_lo, math.cos(a_lo), cdf)
    u1 = _u_of(a_hi, math.cos(a_hi), cdf)
    return _mark_u(mask, u0, u1)


@kernel
def _beyond_border(x, y, w, h, sgn, dsx, dsy, cx, cy, f_px, p, basis, radius_world, cdf):
    """Bits of the directions whose end point P + R w projects beyond the border on this side.

    That is, beyond the plane through the eye, the border point of the side and the slice axis
    (basis (A, V, O) and cdf: the slice's, :func:`_slice_basis`).
    """
    px, py, pz = p
    ax, ay, az, vx, vy, vz, ox, oy, oz = basis
    gamma = cdf[0]
    tb = np.inf
    if dsx * sgn > 1e-12:
        tb = min(tb, (w - (x + 0.5)) / (dsx * sgn))
    elif dsx * sgn < -1e-12:
        tb = min(tb, (x + 0.5) / (-dsx * sgn))
    if dsy * sgn > 1e-12:
        tb = min(tb, (h - (y + 0.5)) / (dsy * sgn))
    elif dsy * sgn < -1e-12:
        tb = min(tb, (y + 0.5) / (-dsy * sgn))
    bsx = x + 0.5 + sgn * dsx * tb
    bsy = y + 0.5 + sgn * dsy * tb
    rx, ry, rz = view_point(bsx, bsy, 1.0, cx, cy, f_px)
    mx = ry * az - rz * ay
    my = rz * ax - rx * az
    mz = rx * ay - ry * ax
    pm = mx * px + my * py + mz * pz
    if pm < 0.0:
        mx = -mx
        my = -my
        mz = -mz
        pm = -pm
    # w(a) = cos(gamma + a) V + sin(gamma + a) O
    mv = mx * vx + my * vy + mz * vz
    mo = mx * ox + my * oy + mz * oz
    amp = math.sqrt(mv * mv + mo * mo)
    out = 0
    if amp > 0.0:
        kap = -pm / (radius_world * amp)
        if kap > -1.0:
            if kap > 1.0:
                kap = 1.0
            ph = math.atan2(mo, mv) - gamma
            ac = math.acos(kap)
            out = _mark_angles(np.int64(0), ph + ac, ph + 2.0 * math.pi - ac, cdf)
    return out


@row_parallel(rows_of(0, 0))  # rows of depth_view
def thickness_map(y0, y1, depth_view, normals, f_px, cx, cy, thickness_world, curv_scale,
                  depth_thick):
    """Per-pixel slab depth: min(T, curv_scale * 2 r |n . u|), r the local radius of curvature,
    into depth_thick[..., 1], beside the depth in depth_thick[..., 0] (the sample loop reads
    both: one cache line serves a sample; the samples of a pixel scatter over hundreds of
    pixels).

    A convex body of curvature radius r is 2 r |n . u| deep along the view ray at a point facing
    the ray at |n . u|: near a curved silhouette the solid is thin and a full slab there is a
    phantom occluder beside the object. Planes (r infinite) keep the full T, however grazing.
    r comes from the normal change to the 4-neighbours on the same surface.
    """
    h, w = depth_view.shape
    for y in range(y0, y1):
        for x in range(w):
            z = depth_view[y, x]
            depth_thick[y, x, 0] = z
            if not (z < np.inf) or curv_scale <= 0.0:
                depth_thick[y, x, 1] = thickness_world
                continue
            px, py, pz = view_point(x + 0.5, y + 0.5, z, cx, cy, f_px)
            nx = normals[y, x, 0]
            ny = normals[y, x, 1]
            nz = normals[y, x, 2]
            kmax = 0.0
            for k in range(4):
                xx = x + (1 if k == 0 else (-1 if k == 1 else 0))
                yy = y + (1 if k == 2 else (-1 if k == 3 else 0))
                if xx < 0 or yy < 0 or xx >= w or yy >= h:
                    continue
                dn0 = normals[yy, xx, 0] - nx
                dn1 = normals[yy, xx, 1] - ny
                dn2 = normals[yy, xx, 2] - nz
                if dn0 == 0.0 and dn1 == 0.0 and dn2 == 0.0:
                    continue      # same normal (a plane): no curvature, whatever the depth
                zq = depth_view[yy, xx]
                if not (abs(zq - z) < SURFACE_JUMP_REL * z):
                    continue
                qx, qy, qz = view_point(xx + 0.5, yy + 0.5, zq, cx, cy, f_px)
                qx -= px
                qy -= py
                qz -= pz
                dl = math.sqrt(qx * qx + qy * qy + qz * qz)
                if dl > 0.0:
                    kk = math.sqrt(dn0 * dn0 + dn1 * dn1 + dn2 * dn2) / dl
                    if kk > kmax:
                        kmax = kk
            plen = math.sqrt(px * px + py * py + pz * pz)
            facing = abs(nx * px + ny * py + nz * pz) / plen
            th = thickness_world
            if kmax > 0.0:
                th = min(th, curv_scale * 2.0 * facing / kmax)
            depth_thick[y, x, 1] = th


#: The scalars of one sample pass (:func:`gtao_main`), built once per frame by
#: :func:`gtao_constants`: each field has one type (float, int or bool), so the kernels compile
#: once. ``c_rot``, ``s_rot``: cos and sin of pi / slices (slice s + 1's screen direction is
#: slice s's turned by that angle); ``seed_shift``: the frame's offset of the slice noise.
GTAOConstants = namedtuple("GTAOConstants", [
    "n_levels", "f_px", "cx", "cy", "radius_world", "thickness_world", "slices", "steps", "div",
    "max_search_px", "min_known_fraction", "seed", "seed_shift", "want_bent", "slice_prior",
    "plane_join", "c_rot", "s_rot"])


@kernel
def _slice_rotation(slices):
    return math.cos(math.pi / slices), math.sin(math.pi / slices)


def gtao_constants(n_levels, f_px, cx, cy, radius_world, thickness_world, slices, steps, div,
                   max_search_px, min_known_fraction, seed, want_bent, slice_prior=False,
                   plane_join=False) -> GTAOConstants:
    """The :class:`GTAOConstants` of a sample pass (see ``ssaopost.ao.gtao`` for the values)."""
    c_rot, s_rot = _slice_rotation(int(slices))
    seed_shift = float(pixel_random(np.int64(0), np.int64(0), np.int64(7), np.int64(seed)))
    return GTAOConstants(int(n_levels), float(f_px), float(cx), float(cy), float(radius_world),
                         float(thickness_world), int(slices), int(steps), int(div),
                         float(max_search_px), float(min_known_fraction), int(seed), seed_shift,
                         bool(want_bent), bool(slice_prior), bool(plane_join), float(c_rot),
                         float(s_rot))


# --------------------------------------------------------------------------------------------
# The stages of one grid pixel: for each slice its basis, the steps, the march of each side
# (occupied, unknown and guessed sectors), the slice's visibility; then the estimator.
# Stages taking arrays are inlined by numba (inline_kernel: the stages are one function, as
# one kernel body was; the confidence flag of the caller is then a constant in each).
# --------------------------------------------------------------------------------------------

@inline_kernel
def _slice_basis(dsx, dsy, view, nrm):
    """The slice through the view vector V along screen direction (dsx, dsy) (pixels, +y down).

    Returns (ok, basis, frame, cdf, pn_len, f_total): ``basis`` (A, V, O): the slice axis
    A = O x V, V, and O, the unit direction in the slice plane orthogonal to V;
    ``frame`` (n, W, 1 / |n_proj|): P's normal, the slice direction W at gamma + pi/2 (the +a
    side) and the inverse length of the normal projected onto the slice plane; ``cdf``
    (gamma, sin, cos, f_mid, G(-pi/2), G(-gamma), 1 / f_total): the closed-form cosine-weighted
    measure of the slice (:func:`_slice_cdf`), gamma the projected normal's angle from V;
    pn_len |n_proj| and f_total the slice's measure. ok False: a slice of no measure (the
    projected normal vanishes), skipped.
    """
    vx, vy, vz = view
    nx, ny, nz = nrm
    # the screen direction in view space (+y up); samples along it lie in the slice
    # plane spanned by V and the component of (dsx, -dsy, 0) orthogonal to V
    d0 = dsx
    d1 = -dsy
    dv = d0 * vx + d1 * vy
    ox = d0 - dv * vx
    oy = d1 - dv * vy
    oz = -dv * vz
    ol = math.sqrt(ox * ox + oy * oy + oz * oz)
    ox /= ol
    oy /= ol
    oz /= ol
    # projected normal: drop the component along the slice axis (O x V)
    ax = oy * vz - oz * vy
    ay = oz * vx - ox * vz
    az = ox * vy - oy * vx
    basis = (ax, ay, az, vx, vy, vz, ox, oy, oz)
    na = nx * ax + ny * ay + nz * az
    pnx = nx - na * ax
    pny = ny - na * ay
    pnz = nz - na * az
    pn_len = math.sqrt(pnx * pnx + pny * pny + pnz * pnz)
    # (one return at the end: inlined stages returning early made the pass slower, see the
    # sample read in _march_side)
    ok = pn_len > 1e-6
    frame = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cdf = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    f_total = 0.0
    if ok:
        g_y = pnx * ox + pny * oy + pnz * oz
        g_x = pnx * vx + pny * vy + pnz * vz
        gamma = math.atan2(g_y, g_x)
        if g_x > 0.0:
            # gamma within (-pi/2, pi/2): its cosine and sine are g_x / r and g_y / r
            g_r = math.sqrt(g_x * g_x + g_y * g_y)
            cg = g_x / g_r
            sg = g_y / g_r
        else:
            gamma = min(max(gamma, -_HALF_PI), _HALF_PI)
            cg = math.cos(gamma)
            sg = math.sin(gamma)
        f_total = cg + gamma * sg
        ok = f_total > 1e-9
        if ok:
            f_mid = 0.5 * cg + (0.5 * gamma - 0.25 * math.pi) * sg
            g_lo = 0.25 * cg - 0.25 * math.pi * sg          # G(-pi/2)
            g_mid = -0.25 * cg - 0.5 * gamma * sg           # G(-gamma)
            # W: the slice direction at gamma + pi/2 (the +a side)
            wx = -sg * vx + cg * ox
            wy = -sg * vy + cg * oy
            wz = -sg * vz + cg * oz
            frame = (nx, ny, nz, wx, wy, wz, 1.0 / pn_len)
            cdf = (gamma, sg, cg, f_mid, g_lo, g_mid, 1.0 / f_total)
    return ok, basis, frame, cdf, pn_len, f_total


@inline_kernel
def _step_table(step_off, step_lvl, step_jit, search_px, steps, n_levels):
    """The screen offsets (px) and pyramid levels of one slice's steps, shared by its sides."""
    for k in range(steps):
        t = (k + step_jit) / steps
        # quadratic step distribution (power 2, as XeGTAO): dense near P
        off = t * t * search_px
        if off < 1.0:
            off = 1.0
        step_off[k] = off
        # local spacing of the steps decides the pyramid level
        spacing = 2.0 * t * search_px / steps
        lvl = 0
        thr = 2.0 * MIP_SPACING_PX
        while lvl < n_levels and spacing >= thr:
            lvl += 1
            thr *= 2.0
        step_lvl[k] = lvl


@inline_kernel
def _continue_last_surface(x, y, sgn, dsx, dsy, search_px, p, pf, pfh, pj, min_h, r2, frame,
                           cdf, normals, cst):
    """A side whose search leaves the array: the last surface seen (flat index pj, offset pf
    from P, height pfh over P's tangent plane) continued along its tangent plane to the
    search end. Returns (extended, the bits it blocks); not extended when the plane does not
    reach the end point's view ray in front of the eye."""
    w = normals.shape[1]
    px, py, pz = p
    pfx, pfy, pfz = pf
    nx, ny, nz = frame[0], frame[1], frame[2]
    pjy = pj // w
    pjx = pj - pjy * w
    pnx_ = np.float64(normals[pjy, pjx, 0])
    pny_ = np.float64(normals[pjy, pjx, 1])
    pnz_ = np.float64(normals[pjy, pjx, 2])
    rx, ry, _ = view_point(x + 0.5 + sgn * dsx * search_px, y + 0.5 + sgn * dsy * search_px, 1.0,
                           cst.cx, cst.cy, cst.f_px)
    den_r = pnx_ * rx + pny_ * ry - pnz_
    num_r = pnx_ * (pfx + px) + pny_ * (pfy + py) + pnz_ * (pfz + pz)
    extended = False
    bits = np.int64(0)
    if den_r != 0.0:
        tr = num_r / den_r
        if tr > 0.0 and tr < np.inf:
            ex_x = tr * rx - px
            ex_y = tr * ry - py
            ex_z = -tr - pz
            h_ext = ex_x * nx + ex_y * ny + ex_z * nz
            if pfh > min_h or h_ext > min_h:
                bits = _mark_segment(np.int64(0), pf, (ex_x, ex_y, ex_z), pfh, h_ext, r2, min_h,
                                     frame, cdf)
            extended = True
    return extended, bits


@inline_kernel
def _plane_join(f, pf, pzs, p, jx, jy, normals):
    """The tangent plane of sample F (at pixel (jx, jy)) continued back to the previous sample's
    view ray beyond that sample (offset pf, depth pzs), where the continuation stays hidden
    behind it. Returns (ok, the continuation's end point, its height over P's tangent
    plane)."""
    px, py, pz = p
    fx, fy, fz = f
    pfx, pfy, pfz = pf
    qnx = np.float64(normals[jy, jx, 0])
    qny = np.float64(normals[jy, jx, 1])
    qnz = np.float64(normals[jy, jx, 2])
    rpx = (pfx + px) / pzs
    rpy = (pfy + py) / pzs
    den_j = qnx * rpx + qny * rpy - qnz
    ok = False
    jx_ = pfx
    jy_ = pfy
    jz_ = pfz
    if den_j != 0.0:
        tj = (qnx * (fx + px) + qny * (fy + py) + qnz * (fz + pz)) / den_j
        if tj > pzs and tj < np.inf:
            ok = True
            jx_ = tj * rpx - px
            jy_ = tj * rpy - py
            jz_ = -tj - pz
    return ok, jx_, jy_, jz_


@inline_kernel
def _march_side(sgn, x, y, z, p, search_px, dsx, dsy, basis, frame, cdf, depth_thick, lev_off,
                lev_w, lev_dt, normals, step_off, step_lvl, cst, with_conf):
    """March one side (sgn +1 or -1) of a slice from P out to the search radius.

    Each sample is a slab from its surface point F back along its view ray (slab depth from
    the thickness map); the part of it within R of P marks the sectors it subtends. Returns
    the side's sector masks (occupied, unknown, seen, assumed, hidden): occupied by a slab,
    the joined surface between samples or a continued plane; unknown: directions whose end
    point projects past the border, when the side saw no surface to continue; seen: occupied
    by the visible surface between samples; assumed: occupied by an assumed slab thickness or
    a continued tangent plane; hidden (``with_conf`` only): free directions whose ray passes
    behind a slab (space no view has seen).

    One piece (over 150 lines): with the slab, the join between samples and the sample read
    as inlined stages of their own the default AO took 5-10 % more CPU time (interleaved
    rounds against the unsplit kernel, as ``benchmarks/ao_accuracy.py --base`` times them).
    """
    h, w = depth_thick.shape[0], depth_thick.shape[1]
    px, py, pz = p
    nx, ny, nz = frame[0], frame[1], frame[2]
    radius_world = cst.radius_world
    r2 = radius_world * radius_world
    min_h = DEPTH_NOISE_REL * z
    mask = np.int64(0)
    unknown = np.int64(0)
    seen = np.int64(0)
    assumed = np.int64(0)
    hidden = np.int64(0)
    own_i = y * w + x
    last_i = own_i
    have_prev = False
    pj_left = PLANE_JOINS_PER_SIDE if cst.plane_join else 0
    pfx = 0.0
    pfy = 0.0
    pfz = 0.0
    pfh = 0.0
    pzs = 0.0
    pth = 0.0
    pj = 0
    for kk in range(cst.steps):
        off = step_off[kk]
        sx = x + 0.5 + sgn * dsx * off
        sy = y + 0.5 + sgn * dsy * off
        if sx < 0.0 or sy < 0.0 or sx >= w or sy >= h:
            # off the array: continue the last surface's tangent plane to the search end,
            # else the directions whose end point P + R w projects beyond the border are
            # unknown
            extended = False
            if have_prev:
                extended, bits = _continue_last_surface(x, y, sgn, dsx, dsy, search_px, p,
                                                        (pfx, pfy, pfz), pfh, pj, min_h, r2,
                                                        frame, cdf, normals, cst)
                mask |= bits
                assumed |= bits
            if not extended:
                unknown |= _beyond_border(x, y, w, h, sgn, dsx, dsy, cst.cx, cst.cy, cst.f_px, p,
                                          basis, radius_world, cdf)
            break
        # the step's depth sample: at full resolution (level 0), else the nearest pixel of its
        # pyramid block; an all-sky block, or the pixel of the previous step or of P, is
        # skipped (written out here: as an inlined helper returning its pixel early, with
        # the stages returning early too, the pass took 1.5x the CPU time,
        # benchmarks/kernel_cpu_ab.py)
        ix = int(sx)
        iy = int(sy)
        lvl = step_lvl[kk]
        if lvl == 0:
            si = iy * w + ix
            if si == last_i or si == own_i:
                continue
            jy = iy
            jx = ix
            zs = np.float64(depth_thick[jy, jx, 0])
            th_s = np.float64(depth_thick[jy, jx, 1])
        else:
            e = lev_off[lvl - 1] + (iy >> lvl) * lev_w[lvl - 1] + (ix >> lvl)
            jx_f = lev_dt[e, 2]
            if jx_f < 0.0:
                continue
            jx = int(jx_f)
            jy = int(lev_dt[e, 3])
            si = jy * w + jx
            if si == last_i or si == own_i:
                continue
            zs = np.float64(lev_dt[e, 0])
            th_s = np.float64(lev_dt[e, 1])
        last_i = si
        if not (zs < np.inf):
            have_prev = False
            continue
        rjx, rjy, _ = view_point(jx + 0.5, jy + 0.5, 1.0, cst.cx, cst.cy, cst.f_px)
        # front point F = Q - P, back point = F + thickness * Q / Z (along the ray)
        fx = rjx * zs - px
        fy = rjy * zs - py
        fz = -zs - pz
        kx = fx + th_s * rjx
        ky = fy + th_s * rjy
        kz = fz - th_s
        fh = fx * nx + fy * ny + fz * nz
        kh = kx * nx + ky * ny + kz * nz
        # a sample R or more behind P in depth: its slab (and any segment whose
        # ends are all that far) lies outside the sphere and marks nothing
        beyond = zs - z >= radius_world
        # both ends below (or within the bias of) the tangent plane: the segment
        # cannot occlude (the common case on flat ground; tested here, as it needs no
        # square root, so most samples make no call)
        if not beyond and (fh > min_h or kh > min_h):
            bits = _mark_segment(np.int64(0), (fx, fy, fz), (kx, ky, kz), fh, kh, r2, min_h,
                                 frame, cdf)
            mask |= bits
            assumed |= bits
        if with_conf:
            if not beyond and (kh > min_h or fh > min_h):
                # behind the slab, out to the sphere: hidden space, free in this estimate
                lk = math.sqrt(kx * kx + ky * ky + kz * kz)
                qlen = math.sqrt(rjx * rjx + rjy * rjy + 1.0)
                ext = (radius_world + lk) / qlen
                bx_ = kx + ext * rjx
                by_ = ky + ext * rjy
                bz_ = kz - ext
                hidden |= _mark_segment(np.int64(0), (kx, ky, kz), (bx_, by_, bz_), kh,
                                        bx_ * nx + by_ * ny + bz_ * nz, r2, min_h, frame, cdf)
        # the depth-buffer surface between this sample and the previous one,
        # when their depths differ by at most their slabs (JOIN_MIN_DEPTH); else, with
        # plane_join, this sample's tangent plane continued back to the previous
        # sample's view ray when the continuation stays hidden behind that sample
        # (the depth buffer does not contradict it): the ground in front of a wall,
        # shorter on screen than a step, still reaches the wall's base. One call
        # site for both (a second one made the whole kernel slower).
        if have_prev and not (beyond and pzs - z >= radius_world):
            join = abs(zs - pzs) <= max(pth, th_s, JOIN_MIN_DEPTH * cst.thickness_world)
            jx_ = pfx
            jy_ = pfy
            jz_ = pfz
            jh_ = pfh
            ok_j = join
            # (the continuation lies on the previous ray beyond that sample, so no
            # higher over P's tangent plane than it, as normals face the camera: with
            # both samples at or below the plane nothing can occlude, and the normal
            # is not read; at grazing ground most jumps are such). Only from a
            # planar sample (slab not thinned by curvature): a curved object's
            # tangent plane does not go on (sky_objects lost 1.2 dB)
            if (not join and pj_left > 0 and zs < pzs and th_s >= cst.thickness_world
                    and (fh > min_h or pfh > min_h)):
                pj_left -= 1
                ok_p, cx_, cy_, cz_ = _plane_join((fx, fy, fz), (pfx, pfy, pfz), pzs, p, jx, jy,
                                                  normals)
                if ok_p:
                    jx_ = cx_
                    jy_ = cy_
                    jz_ = cz_
                    jh_ = jx_ * nx + jy_ * ny + jz_ * nz
                    ok_j = True
            if ok_j and (jh_ > min_h or fh > min_h):
                bits = _mark_segment(np.int64(0), (jx_, jy_, jz_), (fx, fy, fz), jh_, fh, r2,
                                     min_h, frame, cdf)
                mask |= bits
                if join:
                    seen |= bits
                else:
                    assumed |= bits
        have_prev = True
        pfx = fx
        pfy = fy
        pfz = fz
        pfh = fh
        pzs = zs
        pth = th_s
        pj = si       # its normal is read only if the border extension needs it
    return mask, unknown, seen, assumed, hidden


@inline_kernel
def _slice_visibility(mask, unknown, seen, assumed, hidden, weight, slice_prior, with_conf):
    """One slice's terms of the ratio estimators, each weighted by the slice's measure:
    (free of all, all, free of known, known, free with the slice prior, guessed).

    A direction already seen blocked is known, whatever lies beyond the border. With the
    slice prior, unknown directions take the visibility of the known part of the same slice.
    Guessed (``with_conf``): unknown directions weighted by how uncertain their prior is (the
    known part's visibility v: 2 v (1 - v)), plus directions blocked only by an assumption
    and free directions behind a slab (see CONF_GUESS_SCALE)."""
    n_unk = _popcount32(unknown & ~mask)
    guess = 0.0
    if with_conf:
        v_k = 1.0
        if NBITS - n_unk > 0:
            v_k = (NBITS - _popcount32(mask | unknown)) / (NBITS - n_unk)
        u_w = 2.0 * v_k * (1.0 - v_k)
        guess = weight * (u_w * n_unk
                          + CONF_ASSUMED_WEIGHT * _popcount32(assumed & ~seen)
                          + CONF_HIDDEN_WEIGHT * _popcount32(hidden & ~mask & ~unknown)
                          ) / NBITS
    free_all = weight * (NBITS - _popcount32(mask)) / NBITS
    n_free_known = NBITS - _popcount32(mask | unknown)
    free_known = weight * n_free_known / NBITS
    known = weight * (NBITS - n_unk) / NBITS
    free_prior = 0.0
    if slice_prior:
        v_unk = 1.0
        if NBITS - n_unk > 0:
            v_unk = n_free_known / (NBITS - n_unk)
        free_prior = weight * (n_free_known + v_unk * n_unk) / NBITS
    return free_all, weight, free_known, known, free_prior, guess


@inline_kernel
def _bent_direction(mask, weight, f_total, basis, cdf):
    """The weighted mid-direction of the free arc around the view vector (debug quality)."""
    vx, vy, vz, ox, oy, oz = basis[3], basis[4], basis[5], basis[6], basis[7], basis[8]
    gamma, sg, cg, f_mid, inv_total = cdf[0], cdf[1], cdf[2], cdf[3], cdf[6]
    u_mid = f_mid * inv_total
    k_mid = min(max(int(math.ceil(u_mid * NBITS - 0.5)), 0), NBITS)
    k_lo = k_mid
    while k_lo > 0 and (mask >> (k_lo - 1)) & 1 == 0:
        k_lo -= 1
    k_hi = k_mid
    while k_hi < NBITS and (mask >> k_hi) & 1 == 0:
        k_hi += 1
    if not (k_hi > k_lo):
        return 0.0, 0.0, 0.0
    t_lo = _inverse_cdf(k_lo / NBITS * f_total, gamma, cg, sg, f_mid)
    t_hi = _inverse_cdf(k_hi / NBITS * f_total, gamma, cg, sg, f_mid)
    tm = 0.5 * (t_lo + t_hi)
    wgt = weight * (k_hi - k_lo) / NBITS
    return (wgt * (math.cos(tm) * vx + math.sin(tm) * ox),
            wgt * (math.cos(tm) * vy + math.sin(tm) * oy),
            wgt * (math.cos(tm) * vz + math.sin(tm) * oz))


@kernel
def _estimate(num_all, den_all, num_known, den_known, num_slice, slice_prior,
              min_known_fraction):
    """AO from the sums: with the slice prior every direction's; else the known directions'
    when they hold over ``min_known_fraction`` of the measure, else all directions' (unknown
    counted free). Clamped to [0, 1], NaN as 0."""
    if slice_prior and den_all > 0.0:
        ao = num_slice / den_all
    elif den_known > min_known_fraction * den_all and den_known > 0.0:
        ao = num_known / den_known
    elif den_all > 0.0:
        ao = num_all / den_all
    else:
        ao = 1.0
    if not (ao >= 0.0):      # also catches NaN
        ao = 0.0
    if ao > 1.0:
        ao = 1.0
    return ao


@inline_kernel
def _bounding_plane_bits(plane, p, basis, frame, cdf, radius_world, r2, min_h):
    """Bits of the slice blocked by the plane a x + b y + c z + d = 0 (camera space, the camera
    on its positive side) within R of P, for P above it: the plane's line in the slice plane
    (P + s V + t O), clipped to the sphere, marked as a segment (:func:`_mark_segment`)."""
    qa, qb, qc, qd = plane
    px, py, pz = p
    vx, vy, vz, ox, oy, oz = basis[3], basis[4], basis[5], basis[6], basis[7], basis[8]
    nx, ny, nz = frame[0], frame[1], frame[2]
    bits = np.int64(0)
    gd = qa * px + qb * py + qc * pz + qd
    pv = qa * vx + qb * vy + qc * vz
    po = qa * ox + qb * oy + qc * oz
    k2 = pv * pv + po * po
    # (one return at the end, as the other inlined stages)
    if gd > min_h and gd < radius_world and gd * gd < r2 * k2:
        kl = math.sqrt(k2)
        fs = -gd * pv / k2
        ft = -gd * po / k2
        half = 0.9999 * math.sqrt(r2 - gd * gd / k2)
        es = -po / kl * half
        et = pv / kl * half
        as_ = fs + es
        at_ = ft + et
        bs_ = fs - es
        bt_ = ft - et
        a = (as_ * vx + at_ * ox, as_ * vy + at_ * oy, as_ * vz + at_ * oz)
        b = (bs_ * vx + bt_ * ox, bs_ * vy + bt_ * oy, bs_ * vz + bt_ * oz)
        ha = a[0] * nx + a[1] * ny + a[2] * nz
        hb = b[0] * nx + b[1] * ny + b[2] * nz
        if ha > min_h or hb > min_h:
            bits = _mark_segment(np.int64(0), a, b, ha, hb, r2, min_h, frame, cdf)
    return bits


def _make_pixel(with_conf):
    """The per-pixel sample pass, compiled with or without the confidence: ``with_conf`` is a
    closure constant, so the default kernel carries none of the confidence code (as a runtime
    flag it made the default pass 9 % slower, measured with ``benchmarks/ao_accuracy.py
    --time``; an argument typed None for the pruned branches still cost 10-15 %). Numba caches
    each variant apart (a closure holding only a bool; the row launchers below are at module
    level, since a closure over a dispatcher is never found in numba's cache by a new
    process, ``tests/test_kernel_cache.py``). The default variant is inlined into its row
    launcher (:func:`_gtao_rows`), the confidence variant is a kernel of its own."""
    @(kernel if with_conf else inline_kernel)
    def _gtao_pixel(xo, yo, depth_view, normals, depth_thick, lev_off, lev_w, lev_dt, cst,
                    step_off, step_lvl, ao_out, bent_out, conf_out, planes):
        """AO of grid pixel (xo, yo) into ao_out (and bent_out, conf_out): the body of
        :func:`gtao_main`, cst its :class:`GTAOConstants`.

        Compile time: a numba helper is compiled once per argument signature. Callers pass
        int64 indices and the helpers get float64 scalars and int64 masks, never float32 reads
        or literals (each mix was a full extra compile of the helper). step_off, step_lvl:
        scratch arrays of ``steps`` entries (:func:`_step_table`); planes (n, 4) float64: the
        bounding planes (:func:`_bounding_plane_bits`).
        """
        # the stages get views that count no references (see _jit.borrowed; the caller
        # holds the arrays)
        normals = borrowed(normals)
        depth_thick = borrowed(depth_thick)
        lev_off = borrowed(lev_off)
        lev_w = borrowed(lev_w)
        lev_dt = borrowed(lev_dt)
        step_off = borrowed(step_off)
        step_lvl = borrowed(step_lvl)
        h, w = depth_view.shape
        x = min(xo * cst.div, w - 1)
        y = min(yo * cst.div, h - 1)
        z = np.float64(depth_view[y, x])
        if cst.want_bent:
            bent_out[yo, xo, 0] = normals[y, x, 0]
            bent_out[yo, xo, 1] = normals[y, x, 1]
            bent_out[yo, xo, 2] = normals[y, x, 2]
        if with_conf:
            conf_out[yo, xo] = 1.0
        radius_world = cst.radius_world
        if not (z < np.inf):
            ao_out[yo, xo] = 1.0
            return
        if radius_world * cst.f_px < z:        # radius under one pixel here: nothing resolvable
            ao_out[yo, xo] = 1.0
            return
        # the screen-space search radius: R projected at P's depth (nearer for a sphere
        # reaching towards the eye), capped
        search_px = radius_world * cst.f_px / max(z - radius_world, NEAR_DEPTH_FRACTION * z)
        search_px = min(search_px, cst.max_search_px)
        p = view_point(x + 0.5, y + 0.5, z, cst.cx, cst.cy, cst.f_px)
        px, py, pz = p
        plen = math.sqrt(px * px + py * py + pz * pz)
        view = (-px / plen, -py / plen, -pz / plen)
        nrm = (np.float64(normals[y, x, 0]), np.float64(normals[y, x, 1]),
               np.float64(normals[y, x, 2]))
        noise_slice = (interleaved_gradient(xo, yo) + cst.seed_shift) % 1.0
        noise_step = pixel_random(xo, yo, np.int64(1), cst.seed)
        num_known = 0.0
        den_known = 0.0
        num_all = 0.0
        den_all = 0.0
        num_slice = 0.0
        guess_w = 0.0           # weighted measure of the directions that rest on a guess
        bx = 0.0
        by = 0.0
        bz = 0.0
        # the bounding planes P stands above within R (the only ones a slice can meet)
        r2 = radius_world * radius_world
        min_h = DEPTH_NOISE_REL * z
        plane_on = 0
        for q in range(min(planes.shape[0], 30)):
            gd = planes[q, 0] * px + planes[q, 1] * py + planes[q, 2] * pz + planes[q, 3]
            if gd > min_h and gd < radius_world:
                plane_on |= 1 << q
        phi0 = noise_slice * math.pi / cst.slices
        dsx_next = math.cos(phi0)
        dsy_next = math.sin(phi0)
        for s in range(cst.slices):
            dsx = dsx_next          # screen direction, +x right, +y down (pixels)
            dsy = dsy_next
            dsx_next = dsx * cst.c_rot - dsy * cst.s_rot
            dsy_next = dsx * cst.s_rot + dsy * cst.c_rot
            ok, basis, frame, cdf, pn_len, f_total = _slice_basis(dsx, dsy, view, nrm)
            if not ok:
                continue
            _step_table(step_off, step_lvl, (noise_step + 0.6180339887498949 * s) % 1.0,
                        search_px, cst.steps, cst.n_levels)
            mask = np.int64(0)
            unknown = np.int64(0)
            seen = np.int64(0)
            assumed = np.int64(0)
            hidden = np.int64(0)
            for side in range(2):
                sgn = 1.0 if side == 0 else -1.0
                m, u, se, a, hd = _march_side(sgn, x, y, z, p, search_px, dsx, dsy, basis,
                                              frame, cdf, depth_thick, lev_off, lev_w, lev_dt,
                                              normals, step_off, step_lvl, cst, with_conf)
                mask |= m
                unknown |= u
                seen |= se
                assumed |= a
                hidden |= hd
            # a bounding plane continues where the depth buffer cannot show it
            for q in range(planes.shape[0] if plane_on else 0):
                if not (plane_on >> q) & 1:
                    continue
                pb = _bounding_plane_bits((planes[q, 0], planes[q, 1], planes[q, 2],
                                           planes[q, 3]), p, basis, frame, cdf, radius_world,
                                          r2, min_h)
                if with_conf:
                    assumed |= pb & ~mask
                mask |= pb
            # the slice's visibility, weighted by its measure |n_proj| (cos g + g sin g)
            weight = pn_len * f_total
            t_all, t_den, t_known, t_den_known, t_slice, t_guess = _slice_visibility(
                mask, unknown, seen, assumed, hidden, weight, cst.slice_prior, with_conf)
            if with_conf:
                guess_w += t_guess
            num_all += t_all
            den_all += t_den
            num_known += t_known
            den_known += t_den_known
            if cst.slice_prior:
                num_slice += t_slice
            if cst.want_bent:
                dbx, dby, dbz = _bent_direction(mask, weight, f_total, basis, cdf)
                bx += dbx
                by += dby
                bz += dbz
        ao_out[yo, xo] = _estimate(num_all, den_all, num_known, den_known, num_slice,
                                   cst.slice_prior, cst.min_known_fraction)
        if with_conf:
            g = guess_w / den_all if den_all > 0.0 else 0.0
            c = 1.0 - CONF_GUESS_SCALE * g
            conf_out[yo, xo] = c if c > 0.0 else 0.0
        if cst.want_bent:
            bl = math.sqrt(bx * bx + by * by + bz * bz)
            if bl > 0.0 and bl < np.inf:
                bent_out[yo, xo, 0] = bx / bl
                bent_out[yo, xo, 1] = by / bl
                bent_out[yo, xo, 2] = bz / bl

    return _gtao_pixel


_gtao_pixel_plain = _make_pixel(False)
_gtao_pixel_conf = _make_pixel(True)


@row_parallel(rows_of(6, 0, weight=64))  # rows of ao_out
def _gtao_rows(y0, y1, depth_view, normals, depth_thick, lev_off, lev_w, lev_dt, ao_out,
               bent_out, cst, planes):
    """Rows y0..y1 of the grid through :func:`_make_pixel`'s variant without the confidence,
    inlined here: its call per pixel (15 arrays, the constants) and the reference counts of
    its arrays took 5-9 % of the pass (benchmarks/kernel_cpu_ab.py, one thread)."""
    wo = ao_out.shape[1]
    step_off_a = np.empty(cst.steps, np.float64)
    step_lvl_a = np.empty(cst.steps, np.int64)
    no_conf_a = np.empty((1, 1), np.float32)
    # the pixel pass gets views that hold no references (see _jit.borrowed): the arrays stay
    # alive here, and the pass's stages then count no references per pixel, slice and side
    depth_view = borrowed(depth_view)
    normals = borrowed(normals)
    depth_thick = borrowed(depth_thick)
    lev_off = borrowed(lev_off)
    lev_w = borrowed(lev_w)
    lev_dt = borrowed(lev_dt)
    step_off = borrowed(step_off_a)
    step_lvl = borrowed(step_lvl_a)
    ao_out = borrowed(ao_out)
    bent_out = borrowed(bent_out)
    no_conf = borrowed(no_conf_a)
    planes = borrowed(planes)
    for yo in range(y0, y1):
        for xo in range(wo):
            _gtao_pixel_plain(xo, yo, depth_view, normals, depth_thick, lev_off, lev_w, lev_dt,
                              cst, step_off, step_lvl, ao_out, bent_out, no_conf, planes)


@row_parallel(rows_of(6, 0, weight=64))  # rows of ao_out
def _gtao_rows_conf(y0, y1, depth_view, normals, depth_thick, lev_off, lev_w, lev_dt, ao_out,
                    bent_out, conf_out, cst, planes):
    """Rows y0..y1 of the grid through :func:`_make_pixel`'s variant with the confidence, a
    kernel of its own (inlined here as well, it tripled this launcher's compile time)."""
    wo = ao_out.shape[1]
    step_off_a = np.empty(cst.steps, np.float64)
    step_lvl_a = np.empty(cst.steps, np.int64)
    # (views without references, as in _gtao_rows: the calls' reference counts are no-ops)
    depth_view = borrowed(depth_view)
    normals = borrowed(normals)
    depth_thick = borrowed(depth_thick)
    lev_off = borrowed(lev_off)
    lev_w = borrowed(lev_w)
    lev_dt = borrowed(lev_dt)
    step_off = borrowed(step_off_a)
    step_lvl = borrowed(step_lvl_a)
    ao_out = borrowed(ao_out)
    bent_out = borrowed(bent_out)
    conf_out = borrowed(conf_out)
    planes = borrowed(planes)
    for yo in range(y0, y1):
        for xo in range(wo):
            _gtao_pixel_conf(xo, yo, depth_view, normals, depth_thick, lev_off, lev_w, lev_dt,
                             cst, step_off, step_lvl, ao_out, bent_out, conf_out, planes)


@row_parallel(rows_of(0, 0))  # entries of lev_idx
def _gather_depth_thick(i0, i1, lev_idx, depth_thick_flat, w, lev_dt):
    """lev_dt[i] = depth_thick_flat[lev_idx[i]], the depth and slab depth of each packed
    pyramid entry, and its pixel's column and row; (inf, 0, -1, -1) for an all-sky entry (-1)."""
    for i in range(i0, i1):
        j = lev_idx[i]
        if j >= 0:
            lev_dt[i, 0] = depth_thick_flat[j, 0]
            lev_dt[i, 1] = depth_thick_flat[j, 1]
            lev_dt[i, 2] = j % w
            lev_dt[i, 3] = j // w
        else:
            lev_dt[i, 0] = np.inf
            lev_dt[i, 1] = 0.0
            lev_dt[i, 2] = -1.0
            lev_dt[i, 3] = -1.0


def gtao_main(depth_view, normals, depth_thick, pyramid, consts: GTAOConstants, ao_out, bent_out,
              conf_out=None, planes=None):
    """Raw (noisy) AO on the grid of every ``div``-th pixel; see the module docstring, pass 4.

    depth_thick: (H, W, 2) depth and slab depth (:func:`thickness_map`); consts: the pass's
    scalars (:func:`gtao_constants`); planes: (n, 4) bounding planes or None. Packs the pyramid
    for the sample loop, then runs
    :func:`_make_pixel`'s kernel over the grid rows.
    """
    # the pyramid levels packed without padding, each entry's depth, slab depth, column and row
    # in one 16-byte record: a far sample then costs one read instead of two dependent misses
    # (and no division of the flat index). float32 holds the coordinates exactly below 2^24.
    h, w = depth_view.shape
    if max(h, w) >= 1 << 24:
        raise ValueError(f"frames up to {(1 << 24) - 1} pixels a side, got {w}x{h}")
    n_levels = consts.n_levels
    nl = max(n_levels, 1)
    lev_off = np.zeros(nl, np.int64)
    lev_w = np.zeros(nl, np.int64)
    idx_parts = []
    total = 0
    for lv in range(n_levels):
        hl, wl = pyramid[lv].shape
        lev_off[lv] = total
        lev_w[lv] = wl
        total += hl * wl
        idx_parts.append(pyramid[lv].ravel())
    lev_idx = (np.concatenate(idx_parts).astype(np.int32, copy=False) if idx_parts
               else np.full(1, -1, np.int32))
    lev_dt = np.empty((lev_idx.size, 4), np.float32)
    _gather_depth_thick(lev_idx, depth_thick.reshape(-1, 2), w, lev_dt)
    del lev_idx, idx_parts      # the sample loop reads lev_dt only
    planes = (np.zeros((0, 4), np.float64) if planes is None
              else np.ascontiguousarray(planes, dtype=np.float64).reshape(-1, 4))
    if conf_out is None:
        _gtao_rows(depth_view, normals, depth_thick, lev_off, lev_w, lev_dt, ao_out, bent_out,
                   consts, planes)
    else:
        _gtao_rows_conf(depth_view, normals, depth_thick, lev_off, lev_w, lev_dt, ao_out,
                        bent_out, conf_out, consts, planes)


@kernel
def _edge_weight(px, py, pz, nx, ny, nz, inv_tol, zq, mx, my, mz, xx, yy, f_px, cx, cy):
    """Cross-bilateral weight of pixel (xx, yy), depth zq and normal (mx, my, mz), for a
    centre P with normal n (0: reject). Scalars only: a helper taking arrays is not inlined
    and its call costs more than the weight (this runs 25 times per grid pixel)."""
    if not (zq < np.inf):
        return 0.0
    qx, qy, qz = view_point(xx + 0.5, yy + 0.5, zq, cx, cy, f_px)
    d = ((qx - px) * nx + (qy - py) * ny + (qz - pz) * nz) * inv_tol
    dn = nx * mx + ny * my + nz * mz
    if dn <= 0.0:
        return 0.0
    dn *= dn
    dn *= dn
    dn *= dn                          # (n_p . n_q)^8
    return dn / (1.0 + d * d)


@row_parallel(rows_of(0, 0, weight=64))  # rows of ao_in
def denoise(y0, y1, ao_in, depth_view, normals, f_px, cx, cy, div, half, plane_tol_rel, ao_out):
    """Cross-bilateral blur of the AO grid (every ``div``-th pixel) over (2 half + 1)^2 taps.

    Weight of neighbour q for centre p: (n_p . n_q)^8 / (1 + (d / (plane_tol_rel Z_p))^2), d the
    distance of q from p's tangent plane. Sky is neither read nor written (AO 1).
    """
    h, w = depth_view.shape
    ho, wo = ao_in.shape
    for yo in range(y0, y1):
        for xo in range(wo):
            x = min(xo * div, w - 1)
            y = min(yo * div, h - 1)
            z = depth_view[y, x]
            if not (z < np.inf):
                ao_out[yo, xo] = 1.0
                continue
            px, py, pz = view_point(x + 0.5, y + 0.5, z, cx, cy, f_px)
            nx = normals[y, x, 0]
            ny = normals[y, x, 1]
            nz = normals[y, x, 2]
            # a window of one value (open ground: AO exactly 1) is its own weighted mean
            v = ao_in[yo, xo]
            uniform = True
            for j in range(max(yo - half, 0), min(yo + half + 1, ho)):
                for i in range(max(xo - half, 0), min(xo + half + 1, wo)):
                    if ao_in[j, i] != v:
                        uniform = False
                        break
                if not uniform:
                    break
            if uniform:
                ao_out[yo, xo] = v
                continue
            inv_tol = 1.0 / (plane_tol_rel * z)
            acc = 0.0
            wsum = 0.0
            for j in range(max(yo - half, 0), min(yo + half + 1, ho)):
                yy = min(j * div, h - 1)
                for i in range(max(xo - half, 0), min(xo + half + 1, wo)):
                    xx = min(i * div, w - 1)
                    wgt = _edge_weight(px, py, pz, nx, ny, nz, inv_tol, depth_view[yy, xx],
                                       normals[yy, xx, 0], normals[yy, xx, 1], normals[yy, xx, 2],
                                       xx, yy, f_px, cx, cy)
                    acc += wgt * ao_in[j, i]
                    wsum += wgt
            if wsum > 0.0:
                ao_out[yo, xo] = acc / wsum
            else:
                ao_out[yo, xo] = ao_in[yo, xo]


@row_parallel(rows_of(1, 0))  # rows of depth_view
def upsample(y0, y1, ao_grid, depth_view, normals, f_px, cx, cy, div, plane_tol_rel, ao_out):
    """Joint bilateral upsampling of the AO grid (sample (i, j) sits at pixel (div i, div j)).

    Each pixel blends the 2x2 grid samples around it: bilinear weight times the edge weight of
    :func:`denoise`. When no sample is on the pixel's surface, the nearest-in-plane one is used.
    """
    h, w = depth_view.shape
    ho, wo = ao_grid.shape
    inv_div = 1.0 / div
    for y in range(y0, y1):
        for x in range(w):
            z = depth_view[y, x]
            if not (z < np.inf):
                ao_out[y, x] = 1.0
                continue
            i0 = x // div
            j0 = y // div
            # the four samples agree (open ground: AO exactly 1): any weighting gives that value
            i1 = min(i0 + 1, wo - 1)
            j1 = min(j0 + 1, ho - 1)
            v = ao_grid[j0, i0]
            if ao_grid[j0, i1] == v and ao_grid[j1, i0] == v and ao_grid[j1, i1] == v:
                ao_out[y, x] = v
                continue
            px, py, pz = view_point(x + 0.5, y + 0.5, z, cx, cy, f_px)
            nx = normals[y, x, 0]
            ny = normals[y, x, 1]
            nz = normals[y, x, 2]
            inv_tol = 1.0 / (plane_tol_rel * z)
            fx = (x - i0 * div) * inv_div
            fy = (y - j0 * div) * inv_div
            acc = 0.0
            wsum = 0.0
            best = -1.0
            best_v = 1.0
            for dj in range(2):
                j = min(j0 + dj, ho - 1)
                yy = min(j * div, h - 1)
                wy_ = fy if dj == 1 else 1.0 - fy
                for di in range(2):
                    i = min(i0 + di, wo - 1)
                    xx = min(i * div, w - 1)
                    wx_ = fx if di == 1 else 1.0 - fx
                    e = _edge_weight(px, py, pz, nx, ny, nz, inv_tol, depth_view[yy, xx],
                                     normals[yy, xx, 0], normals[yy, xx, 1], normals[yy, xx, 2],
                                     xx, yy, f_px, cx, cy)
                    if e > best:
                        best = e
                        best_v = ao_grid[j, i]
                    wgt = (wx_ * wy_ + 1e-3) * e
                    acc += wgt * ao_grid[j, i]
                    wsum += wgt
            if wsum > 1e-4:
                ao_out[y, x] = acc / wsum
            else:
                ao_out[y, x] = best_v
