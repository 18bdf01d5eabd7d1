"""Horizon-based ambient occlusion that converges to a ray-traced AO pass.

:func:`compute_gtao` estimates, per pixel, the cosine-weighted fraction of hemisphere directions
whose ray leaves the surface unblocked within ``radius_world`` (hard cut-off, as Cycles' AO
pass). The method is the GTAO family (slices through the view vector, closed-form cosine-weighted
arcs weighted by the projected normal) with a visibility bitmask of finite-thickness slabs;
see :mod:`ssaopost._kernels.gtao` for the passes and the departures from the papers.

Quality presets (slices per pixel, steps per side, grid divisor: 2 = AO at every second pixel,
denoised on that grid and upsampled edge-aware). Measured
on the three 640x360 reference scenes (xPSNR in dB against the
Cycles AO pass; time ratio against the hemisphere kernel at 64 samples in the same run, median
of 5, shared 2-core machine: 0.8-1.3 when quiet, up to 1.6 when loaded), thickness 0.75 R:

=========  ============  =======  ============  ======  ==============
quality    grid          cornell  sphere_plane  stairs  time / hemi-64
=========  ============  =======  ============  ======  ==============
low        2 x 4, /2     20.9     19.8          19.2    0.7-1.0
medium     2 x 6, /2     23.1     22.3          20.1    0.8-1.5
high       2 x 8, /2     24.3     23.4          20.4    1.0-1.6
ultra      4 x 12, /2    25.7     22.4          20.5    2.0-3.1
=========  ============  =======  ============  ======  ==============

(The paper's hemisphere kernel, 64 samples: 14.3 / 12.9 / 12.6 dB.) Those numbers predate the
off-screen slice prior (:data:`SLICE_PRIOR`) and a faster main kernel (15-23 %
less time; the same AO on every frame checked with the slice prior on;
its cos/sin of gamma can differ from the old ones in the last bit, which without the prior can
flip an exact tie of the known-fraction switch); docs/accuracy.md has the current
figures. Stairs' remaining error is mostly the outer 5 % band, where the lowest riser's crease
with the step below and the side wall's corner lie off screen (no screen-space data shows
them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._kernels import gtao as _k
from ..geometry.camera import Camera
from ..settings import AOSettings

#: (slices, steps per side, grid divisor) for each ``--ao-quality``; divisor 2 computes AO at
#: every second pixel and upsamples it edge-aware. See the module docstring for the numbers.
QUALITY_PRESETS = {
    "low": (2, 4, 2),
    "medium": (2, 6, 2),
    "high": (2, 8, 2),
    "ultra": (4, 12, 2),
}

#: Frames of at least this many pixels (1200^2, e.g. 1920x1080 or 1920x800) compute AO on a grid
#: one step coarser than the preset's (divisor 2 -> 3): the same scene has three times the
#: pixels per feature at 1080p than at 640x360, and the edge-aware upsampling keeps silhouettes.
#: Measured on the five generated bench scenes rendered at
#: 1920x1080 (144 AO rays): 'high' divisor 3 against 2 changes xPSNR by -0.07..+0.05 dB and
#: takes 0.51-0.66 of the time ('low' -0.16..+0.03 dB, 'ultra' -0.05..+0.01 dB); at 640x360 the
#: same step costs up to 1.1 dB (fence), so smaller frames keep the preset's grid. Divisor 4 at
#: 1080p cost up to 0.22 dB and is not used. The size is the array's, overscan included, so a
#: crop that crosses the threshold changes the grid (and the AO's noise pattern) with it.
HD_GRID_MIN_PIXELS = 1200 * 1200

#: Frames of at least this many pixels (2400^2: 3840x2160 and larger; 2560x1440 stays under)
#: go one step coarser again (divisor 2 -> 4). Measured on three
#: generated scenes rendered at 3840x2160 (100 AO rays): 'high' divisor 4 against 3 changed
#: xPSNR by +0.02 (corner_contact 21.11 -> 21.13, fence 28.07 -> 28.09) and -0.16 dB
#: (grazing_floor 26.07 -> 25.91) at 0.70-0.80 of the AO time ('low' -0.05..+0.02, 'ultra'
#: -0.05..+0.06); divisor 5 cost up to 0.27 dB and is not used.
UHD_GRID_MIN_PIXELS = 2400 * 2400


def grid_divisor(quality: str, height: int, width: int) -> int:
    """Grid divisor of a preset for a frame of height x width pixels (see HD_GRID_MIN_PIXELS
    and UHD_GRID_MIN_PIXELS)."""
    div = QUALITY_PRESETS[quality][2]
    if height * width >= HD_GRID_MIN_PIXELS:
        div += 1
    if height * width >= UHD_GRID_MIN_PIXELS:
        div += 1
    return div


#: The screen-space search never goes beyond this many pixels (bounded cost for huge radii;
#: far steps read the min-depth pyramid instead of skipping thin occluders).
MAX_SEARCH_PX = 512.0

#: Slab depth limit near curved silhouettes (see ``_kernels.gtao.thickness_map``); 0 disables.
CURVATURE_SCALE = 1.0

#: Pyramid levels at most (2^5 = 32 px blocks).
MAX_PYRAMID_LEVELS = 5

#: If the known directions carry less than this fraction of the hemisphere measure, unknown
#: directions count as visible (a pixel in a corner with a huge radius still gets an answer).
MIN_KNOWN_FRACTION = 0.25

#: Off-screen priors (measured on the 3 Cycles refscenes and
#: the 5 generated bench scenes, 'high'). SLICE_PRIOR: the unknown directions of a side that saw
#: no surface before leaving the array get the visibility of the known part of the same slice
#: (instead of the pooled visibility of all slices): sphere_plane 23.4 -> 29.5 dB, depth_range
#: 21.6 -> 22.9, 8-scene mean 26.0 -> 26.9, worst scene -0.02 dB.
SLICE_PRIOR = True

#: At a depth jump between two samples of a side, the farther-out sample's tangent plane is
#: continued back to the previous sample's view ray when the continuation stays hidden behind
#: that sample (see ``_kernels.gtao``): the ground in front of a wall or column, shorter on
#: screen than the step between samples, still occludes its base. Only planar samples (slab
#: not thinned by curvature) are continued. Measured with ``benchmarks/ao_accuracy.py``
#: (docs/ao-accuracy.md): no scene of the 9 refscenes and 5 generated ones loses, cornell
#: +0.17, sphere_plane +0.29, street +0.20, depth_range +0.52, grazing_floor +6.7 dB; False
#: gives the previous output bit for bit.
PLANE_JOIN = True

#: The join rule (``_kernels.gtao.JOIN_MIN_DEPTH``): two consecutive samples of a side are
#: joined by the depth-buffer surface between them only when their depths differ by at most the
#: larger of their slab depths (T, or less near a curved silhouette or on bumpy normals) or
#: JOIN_MIN_DEPTH * T. Joining every pair under T walled a curved silhouette down to the
#: bump-mapped ground seen behind it (organic's chins: the ground there too dark, with high
#: confidence). Measured with ``benchmarks/ao_accuracy.py`` (docs/ao-accuracy.md): organic
#: 22.02 -> 24.84 dB, no scene of the 9 refscenes and 7 generated ones down by more than 0.04.
#: The nearer sample's slab alone reached a refscene mean of 27.03 dB but cost fence and poles
#: 0.35 dB (thin curved bars lose their joins).

#: Bounding planes: at most this many large planes of the frame with no visible point behind
#: them (a ground, a floor, a room's walls: see :func:`bounding_planes`) are taken to continue
#: where the depth buffer cannot show them (off screen, behind objects); 0 disables. Measured
#: with ``benchmarks/ao_accuracy.py`` (docs/ao-accuracy.md): no scene of the 9 refscenes and 7
#: generated ones loses; column_rows +3.9, organic +3.3, cornell +3.7, corner_contact +7.6 dB;
#: a fourth plane changed nothing, one plane left cornell and corner_contact 3.4-7.3 dB lower.
BOUNDING_PLANES = 3
#: A bounding plane must hold at least this fraction of the frame's geometry samples, within
#: BOUNDING_PLANE_TOL_REL of their depth; at most BOUNDING_PLANE_BEHIND of them may lie
#: farther behind it than that. A floor seen at grazing angles below a backdrop covers few
#: rows (5-10 % of the samples in the bokeh scenes, stairs, cornell's side wall, the generated
#: fence and poles, less the samples near the crease that the backdrop's plane claims first)
#: and is where the screen-space march loses most (its samples differ in depth by more than
#: a slab, so they are not joined): 0.1 left those floors out (bokeh scenes +4.6, fence +2.1,
#: poles +2.1, cornell +1.0 dB with 0.05; 0.02 and 0.03 find the same planes; no scene of the
#: 9 + 7 loses, nor of 24 camera variants, benchmarks/ao_camera_variants.py;
#: docs/ao-accuracy.md). The "nothing behind" test (BOUNDING_PLANE_BEHIND), not the size, is
#: what keeps table tops and box faces out.
BOUNDING_PLANE_MIN_FRACTION = 0.05
BOUNDING_PLANE_TOL_REL = 0.01
BOUNDING_PLANE_BEHIND = 0.002

#: Rejected, measured: a "down" prior (free directions of a side that left the array pointing to
#: camera -Y, past the border, counted as partly blocked for pixels whose search saw an occluder
#: and no sky; the frame bottom often cuts a wall just above a floor). Visibility 0.5 lifted
#: stairs from 20.4 to 21.9 dB (8-scene mean 26.0 -> 26.8) but bets that camera -Y is world
#: down (wrong for a rolled or tilted camera), was tuned on the scenes it is scored on, still
#: left stairs under 22 dB and cost the fence scene 0.7 dB; the code was removed.

#: Denoiser: 5x5 grid taps; a neighbour 2 % of the depth off the tangent plane gets half weight;
#: normals weigh as (n_p . n_q)^8 (a 30 degree crease: 0.32).
DENOISE_HALF = 2
DENOISE_PLANE_TOL_REL = 0.02

#: Multi-bounce fit of Jimenez et al. 2016 (eq. 10): ao' = max(ao, ((a ao + b) ao + c) ao).
_MB = ((2.0404, -0.3324), (-4.7951, 0.6417), (2.7552, 0.6903))


@dataclass
class GTAOResult:
    """ao: (H, W) float32 in [0, 1], 1 unoccluded and on sky. bent_normals: (H, W, 3) or None."""

    ao: np.ndarray
    bent_normals: np.ndarray | None = None
    #: (H, W) float32 0..1 with ``confidence=True``: 1 where the AO rests on seen geometry,
    #: lower where on off-screen extrapolation or an assumed thickness (None otherwise)
    confidence: np.ndarray | None = None


def _check_rect(valid_rect, w, h):
    if valid_rect is None:
        return (0, 0, w, h)
    x0, y0, x1, y1 = (int(v) for v in valid_rect)
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ValueError(f"valid_rect {valid_rect!r} must satisfy 0 <= x0 < x1 <= {w} and "
                         f"0 <= y0 < y1 <= {h}")
    return (x0, y0, x1, y1)


def multibounce(ao: np.ndarray, albedo: np.ndarray) -> np.ndarray:
    """Jimenez et al.'s multi-bounce approximation; albedo (H, W) or (H, W, 3) (luminance used)."""
    alb = np.asarray(albedo, dtype=np.float32)
    if alb.ndim == 3:
        alb = alb[..., :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    alb = np.clip(np.nan_to_num(alb, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    a = _MB[0][0] * alb + _MB[0][1]
    b = _MB[1][0] * alb + _MB[1][1]
    c = _MB[2][0] * alb + _MB[2][1]
    out = np.maximum(ao, ((a * ao + b) * ao + c) * ao)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def compute_gtao(depth_view: np.ndarray, normal_view: np.ndarray | None, camera: Camera,
                 settings: AOSettings, radius_world: float, *, valid_rect=None,
                 prepared_normals: bool = False,
                 confidence: bool = False) -> GTAOResult:
    """Ground-truth-style ambient occlusion of one frame.

    Parameters
    ----------
    depth_view : (H, W) planar depth (float32 preferred), +inf = sky. NaN, <= 0 and non-finite
        values are treated as sky.
    normal_view : (H, W, 3) camera-space normals, or None. Zero, NaN or infinite vectors mean
        "unknown": the normal is rebuilt from depth there (always, when None).
    camera : the resolved camera (f_px, cx, cy in array pixels).
    settings : ``quality`` (preset, see :data:`QUALITY_PRESETS`), ``grid`` (None: by frame
        size, :func:`grid_divisor`), ``thickness`` (slab depth of
        each depth sample as a fraction of the radius), ``denoise``, ``seed``,
        ``bent_normals``. (The multi-bounce term of an albedo pass is :func:`multibounce`,
        applied by the caller to the AO this returns.)
    radius_world : AO distance in scene units (hard cut-off).
    valid_rect : (x0, y0, x1, y1), the part of the array that is the real screen; the rest is
        overscan. Overscan pixels are sampled like any other and AO is computed everywhere;
        only samples outside the array are unknown (their half-slices are dropped, so AO does
        not fade toward the border).
    prepared_normals : ``normal_view`` is already what :func:`ssaopost.geometry.normals.prepare_normals`
        returns for this depth (unit, facing the camera, rebuilt where unusable): used as it
        is, without the copy and repair pass (the pipeline's case). Only for a depth whose
        non-geometry pixels are already +inf (:func:`ssaopost.geometry.camera.linearize_depth`'s
        output): with 0, negative or NaN depths the two repairs see different sky.

    confidence : also return the per-pixel confidence (computed in the same sample pass: the
        weighted fraction g of the hemisphere that rests on a guess, conf = 1 - 2 g, clamped;
        denoised and upsampled like the AO).

    Returns
    -------
    GTAOResult
    """
    depth = np.asarray(depth_view)
    if depth.ndim != 2:
        raise ValueError(f"depth_view must be (H, W), got shape {depth.shape}")
    h, w = depth.shape
    _check_rect(valid_rect, w, h)
    from .._kernels.image import finish_ao, planar_depth

    clean = np.empty((h, w), np.float32)
    row_min = np.empty(h, np.float64)
    # a copy with NaN, <= 0 and infinite depths as +inf, and the nearest depth per row
    planar_depth(np.ascontiguousarray(depth, dtype=np.float32), np.inf, clean, row_min)
    depth = clean
    want_bent = bool(getattr(settings, "bent_normals", False))
    radius_world = float(radius_world)
    nearest = float(row_min.min()) if h else math.inf
    if (not math.isfinite(nearest) or not (radius_world > 0 and math.isfinite(radius_world))
            or radius_world * camera.f_px < nearest):
        # no geometry, or the radius is under one pixel everywhere: nothing to resolve
        bent = None
        if want_bent:
            bent = np.zeros((h, w, 3), np.float32)
            bent[..., 2] = 1.0
            if normal_view is not None:
                bent = _normals(depth, normal_view, camera)
        return GTAOResult(np.ones((h, w), np.float32), bent,
                          np.ones((h, w), np.float32) if confidence else None)

    if prepared_normals and normal_view is not None:
        normals = np.ascontiguousarray(normal_view, dtype=np.float32)
        if normals.shape != (h, w, 3):
            raise ValueError(f"normal_view must be {(h, w, 3)}, got {normals.shape}")
    else:
        normals = _normals(depth, normal_view, camera)
    slices, steps, _ = QUALITY_PRESETS[settings.quality]
    div = grid_divisor(settings.quality, h, w) if settings.grid is None else int(settings.grid)
    n_levels = int(min(MAX_PYRAMID_LEVELS, max(0, math.floor(math.log2(max(min(h, w), 1))) - 1)))
    pyramid = _k.build_min_pyramid(depth, n_levels)
    thickness_world = float(settings.thickness) * radius_world
    depth_thick = np.empty((h, w, 2), np.float32)
    _k.thickness_map(depth, normals, float(camera.f_px), float(camera.cx), float(camera.cy),
                     thickness_world, float(CURVATURE_SCALE), depth_thick)
    ho, wo = -(-h // div), -(-w // div)
    raw = np.empty((ho, wo), np.float32)
    bent = np.empty((ho, wo, 3), np.float32) if want_bent else np.empty((1, 1, 3), np.float32)
    max_search = float(min(MAX_SEARCH_PX, max(h, w)))
    conf_raw = np.empty((ho, wo), np.float32) if confidence else None
    fpx, cx, cy = float(camera.f_px), float(camera.cx), float(camera.cy)
    consts = _k.gtao_constants(n_levels, fpx, cx, cy, radius_world, thickness_world, slices,
                               steps, div, max_search, MIN_KNOWN_FRACTION, settings.seed,
                               want_bent, SLICE_PRIOR, PLANE_JOIN)
    planes = bounding_planes(depth, normals, camera) if BOUNDING_PLANES > 0 else None
    _k.gtao_main(depth, normals, depth_thick, pyramid, consts, raw, bent, conf_raw, planes)

    def to_full_resolution(grid):
        # the edge-aware blur on the grid, then the joint bilateral upsampling to every pixel
        if settings.denoise:
            out = np.empty_like(grid)
            _k.denoise(grid, depth, normals, fpx, cx, cy, int(div), DENOISE_HALF,
                       DENOISE_PLANE_TOL_REL, out)
            grid = out
        if div > 1:
            full = np.empty((h, w), np.float32)
            _k.upsample(grid, depth, normals, fpx, cx, cy, int(div), DENOISE_PLANE_TOL_REL, full)
            grid = full
        return grid

    ao = to_full_resolution(raw)
    if div > 1 and want_bent:
        # debug output: each pixel takes the nearest grid sample (grid pixel i sits at
        # pixel div * i), at most div / 2 px away
        iy = np.minimum(np.rint(np.arange(h) / div).astype(np.int64), bent.shape[0] - 1)
        ix = np.minimum(np.rint(np.arange(w) / div).astype(np.int64), bent.shape[1] - 1)
        bent = np.ascontiguousarray(bent[iy[:, None], ix[None, :]])
    conf = None
    if confidence:
        conf = to_full_resolution(conf_raw)
        conf = np.clip(np.nan_to_num(conf, nan=0.0), 0.0, 1.0).astype(np.float32)
        conf[~np.isfinite(depth)] = 1.0
    finish_ao(ao, depth)    # ours (H, W) float32: NaN -> 1, clamped to [0, 1], sky 1
    return GTAOResult(ao, bent if want_bent else None, conf)


def bounding_planes(depth, normals, camera, max_planes=None, samples=2048, candidates=64):
    """Up to ``max_planes`` (default :data:`BOUNDING_PLANES`) planes (K, 4) float64, rows
    (a, b, c, d) with a x + b y + c z + d = 0 in camera space and the camera on the positive
    side, each holding at least BOUNDING_PLANE_MIN_FRACTION of the frame's geometry with
    (nearly) no visible point behind it: a ground, a floor, a room's wall.

    A surface that bounds everything visible continues where the frame does not show it (off
    screen, behind the objects standing on it) as far as any single view can tell; a table top
    or a box face has visible points behind its plane and is not one. Candidates are the
    tangent planes of ``candidates`` geometry samples (from ``normals``); the best candidate is
    refitted to its inliers' positions by least squares (depth is exact where bump-mapped
    normals are not). About 2 ms per frame (``samples`` x ``candidates`` tests, any size).
    """
    k_max = BOUNDING_PLANES if max_planes is None else int(max_planes)
    out = np.zeros((0, 4), np.float64)
    h, w = depth.shape
    if k_max <= 0 or h * w == 0:
        return out
    step = max(1, int(math.sqrt(h * w / samples)))
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    z = depth[ys, xs].astype(np.float64)
    ok = np.isfinite(z)
    m = int(ok.sum())
    if m < 64:
        return out
    z = z[ok]
    f, cx, cy = float(camera.f_px), float(camera.cx), float(camera.cy)
    pts = np.stack(((xs[ok] + 0.5 - cx) / f * z, -(ys[ok] + 0.5 - cy) / f * z, -z), axis=1)
    nrm = normals[ys[ok], xs[ok]].astype(np.float64)
    tol = BOUNDING_PLANE_TOL_REL * z
    pick = np.linspace(0, m - 1, min(candidates, m)).astype(np.int64)
    cn = nrm[pick]
    cn_len = np.linalg.norm(cn, axis=1)
    good = cn_len > 0.5
    cn = cn[good] / cn_len[good, None]
    cd = -np.einsum("ij,ij->i", cn, pts[pick][good])
    free = np.ones(m, bool)
    planes = []
    if cn.shape[0] == 0:
        return out
    dist = pts @ cn.T + cd[None, :]                         # (m, C) signed distances
    # (counts as float32 products, exact below 2^24 samples: numpy's integer matmul has no
    # BLAS and took most of this function's time)
    near = (np.abs(dist) < tol[:, None]).astype(np.float32)
    bounding = np.count_nonzero(dist < -tol[:, None], axis=0) / m <= BOUNDING_PLANE_BEHIND
    for _ in range(k_max):
        score = np.where(bounding, free.astype(np.float32) @ near, -1.0)
        best = int(np.argmax(score))
        if score[best] < BOUNDING_PLANE_MIN_FRACTION * m:
            break
        plane = np.append(cn[best], cd[best])
        for shrink in (1.0, 0.2, 0.2):                      # refit on the inliers' positions
            sel = (np.abs(pts @ plane[:3] + plane[3]) < shrink * tol) & free
            if sel.sum() < 3:
                break
            # weighted by 1 / z^2: each residual relative to its depth, as the tolerance
            wgt = 1.0 / (z[sel] * z[sel])
            c0 = (pts[sel] * wgt[:, None]).sum(axis=0) / wgt.sum()
            e = pts[sel] - c0
            n_fit = np.linalg.eigh((e * wgt[:, None]).T @ e)[1][:, 0]
            d_fit = -float(n_fit @ c0)
            if d_fit < 0.0:                                 # the camera on the positive side
                n_fit, d_fit = -n_fit, -d_fit
            plane = np.append(n_fit, d_fit)
        dist = pts @ plane[:3] + plane[3]
        sel = (np.abs(dist) < tol) & free
        if (dist < -tol).mean() > BOUNDING_PLANE_BEHIND or sel.sum() < BOUNDING_PLANE_MIN_FRACTION * m:
            break
        planes.append(plane)
        free &= ~sel
    return np.array(planes, np.float64).reshape(-1, 4) if planes else out


def _normals(depth, normal_view, camera):
    """Unit camera-space normals facing the camera, zero on sky: a copy of ``normal_view``
    repaired as the pipeline repairs it (rebuilt from depth where unusable; everywhere when
    None)."""
    from .._kernels.normals import repair_normals

    h, w = depth.shape
    if normal_view is None:
        out = np.zeros((h, w, 3), np.float32)
    else:
        out = np.array(normal_view, dtype=np.float32, order="C")
        if out.shape != (h, w, 3):
            raise ValueError(f"normal_view must be {(h, w, 3)}, got {out.shape}")
    repair_normals(out, depth, float(camera.f_px), float(camera.cx), float(camera.cy),
                   np.empty((h, 2), np.int64))
    return out
