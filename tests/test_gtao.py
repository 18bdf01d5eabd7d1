"""GTAO: analytic invariants, robustness sweeps, determinism and a slow reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ssaopost._kernels import gtao as K
from ssaopost._kernels._jit import threads
from ssaopost._kernels.noise import interleaved_gradient, pixel_random
from ssaopost._kernels.normals import repair_normals
from ssaopost.ao import gtao as gtao_mod
from ssaopost.ao.gtao import QUALITY_PRESETS, compute_gtao, grid_divisor, multibounce
from ssaopost.geometry.camera import Camera
from ssaopost.settings import AOSettings


def _py(fn):
    """The plain Python function of a kernel (itself under NUMBA_DISABLE_JIT=1)."""
    return getattr(fn, "py_func", fn)


def _camera(w, h, f):
    return Camera(w, h, float(f), w / 2, h / 2, 50.0, 36.0)


def _rays(w, h, f):
    i = (np.arange(w) + 0.5 - w / 2) / f
    j = -(np.arange(h) + 0.5 - h / 2) / f
    dx, dy = np.meshgrid(i, j)
    return dx, dy


def _tilted_plane(w, h, f, tilt_deg, d0, zmax=np.inf):
    """Plane through (0, 0, -d0) whose normal is +Z tilted by ``tilt_deg`` towards +Y."""
    t = math.radians(tilt_deg)
    n = np.array([0.0, math.sin(t), math.cos(t)])
    dx, dy = _rays(w, h, f)
    den = n[0] * dx + n[1] * dy - n[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (-n[2] * d0) / den
    z = np.where((z > 0) & (z < zmax), z, np.inf).astype(np.float32)
    normals = np.broadcast_to(n.astype(np.float32), (h, w, 3)).copy()
    return z, normals


def _crease(w, h, f, wall_x, floor_y=-1.0, pitch_deg=-40.0):
    """Camera pitched down over a floor y=floor_y meeting a wall x=wall_x (normal -x)."""
    p = math.radians(pitch_deg)
    c, s = math.cos(p), math.sin(p)
    dx, dy = _rays(w, h, f)
    dz = -np.ones_like(dx)
    wx, wy = dx, c * dy - s * dz
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(wy < 0, floor_y / wy, np.inf)
        t_wall = np.where(wx > 0, wall_x / wx, np.inf)
    t_wall = np.where(wy * t_wall >= floor_y, t_wall, np.inf)
    t_floor = np.where(wx * t_floor <= wall_x, t_floor, np.inf)
    t = np.minimum(t_floor, t_wall)
    floor = (t_floor <= t_wall) & np.isfinite(t)
    n_world = np.where(floor[..., None], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0])
    ny = c * n_world[..., 1] + s * n_world[..., 2]
    nz = -s * n_world[..., 1] + c * n_world[..., 2]
    normals = np.stack([n_world[..., 0], ny, nz], -1).astype(np.float32)
    return t.astype(np.float32), normals, wall_x - wx * t, floor


def _settings(**kw):
    kw.setdefault("method", "gtao")
    return AOSettings(**kw)


def test_fronto_parallel_plane_is_unoccluded():
    z = np.full((48, 64), 3.0, np.float32)
    n = np.zeros((48, 64, 3), np.float32)
    n[..., 2] = 1.0
    for normals in (n, None):
        ao = compute_gtao(z, normals, _camera(64, 48, 50), _settings(), 1.0).ao
        assert ao.dtype == np.float32 and ao.shape == z.shape
        assert ao.min() >= 0.999


@pytest.mark.parametrize("half", [False, True])
@pytest.mark.parametrize("tilt", [60.0, 85.0])
def test_grazing_plane_has_no_acne(tilt, half):
    # at 85 degrees the rows run from depth 1 to ~226; scaled by 4.4 (radius too) to ~1000
    w = h = 96
    f = 100.0
    t = math.radians(tilt)
    z_min_per_d0 = math.cos(t) / (math.cos(t) + 0.475 * math.sin(t))   # bottom row
    z0, n = _tilted_plane(w, h, f, tilt, 1.0 / z_min_per_d0)
    for scale in (1.0, 4.4):
        z = z0 * np.float32(scale)
        if half:
            z = np.where(np.isfinite(z), z.astype(np.float16).astype(np.float32), np.inf)
        finite = z[np.isfinite(z)]
        assert finite.min() < 1.1 * scale and finite.max() > (200.0 if tilt > 80 else 4.0) * scale
        for normals, denoise in ((n, False), (n, True), (None, False), (None, True)):
            ao = compute_gtao(z, normals, _camera(w, h, f), _settings(denoise=denoise),
                              1.0 * scale).ao
            assert ao[np.isfinite(z)].min() >= 0.99


def _analytic_crease(d, radius):
    a = np.clip(d / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / math.pi


@pytest.mark.parametrize("hd_grid", [0, 1, 2])
def test_floor_next_to_wall_matches_analytic(hd_grid, monkeypatch):
    # Cosine-weighted fraction of the floor's hemisphere that hits an infinite wall within R at
    # distance d: the disc segment beyond a = d / R (Nusselt analogue). hd_grid: the coarser
    # grids of large frames (divisor 3, 4), forced on this small frame (144 px for divisor 4,
    # about as many grid samples as divisor 3 has on 96 px).
    if hd_grid >= 1:
        monkeypatch.setattr(gtao_mod, "HD_GRID_MIN_PIXELS", 0)
    if hd_grid >= 2:
        monkeypatch.setattr(gtao_mod, "UHD_GRID_MIN_PIXELS", 0)
    w = h = 144 if hd_grid == 2 else 96
    radius = 0.5
    z, n, dist, floor = _crease(w, h, 60.0, 0.3)
    ao = compute_gtao(z, n, _camera(w, h, 60.0), _settings(quality="ultra"), radius).ao
    m = floor & (dist > 0.02) & (dist < 0.6)
    m[int(0.6 * h):] = False        # lower rows: the wall near P runs off the frame
    err = ao[m] - _analytic_crease(dist[m], radius)
    # Tolerance: measured RMSE 0.074 / bias +0.024 at ultra (0.083 / +0.043 at high); on the
    # divisor-3 grid 0.087 / +0.026 (0.103 / +0.049 at high: 96 px is small for it), on the
    # divisor-4 grid (144 px) 0.098 / +0.028. The
    # residual is the screen-space limit (wall parts behind the floor point are seen edge-on,
    # the slabs are 0.5 R deep) rather than noise; the bound guards against regressions.
    assert math.sqrt(float(np.mean(err ** 2))) < 0.11
    assert abs(float(np.mean(err))) < 0.07
    # the trend is right: near the crease clearly darker than far from it
    near = ao[m & (dist < 0.1)].mean()
    far = ao[m & (dist > 0.5)].mean()
    assert near < 0.8 and far > 0.95


def test_grid_divisor_coarser_only_on_large_frames():
    for q, (_, _, div) in QUALITY_PRESETS.items():
        assert grid_divisor(q, 360, 640) == div
        assert grid_divisor(q, 720, 1280) == div
        assert grid_divisor(q, 1080, 1920) == div + 1
        assert grid_divisor(q, 1440, 2560) == div + 1
        assert grid_divisor(q, 2160, 3840) == div + 2
        assert grid_divisor(q, 2400, 2400) == div + 2


def test_fixed_grid_overrides_the_frame_size_rule():
    """``grid`` fixes the divisor: the preset's own value reproduces the default on a small
    frame exactly, other values change the AO (1: every pixel, no upsampling)."""
    h, w, f = 40, 48, 50.0
    z, n, _dist, _floor = _crease(w, h, f, wall_x=0.6)
    cam = _camera(w, h, f)
    default = compute_gtao(z, n, cam, _settings(), 0.5).ao
    assert grid_divisor("high", h, w) == 2
    np.testing.assert_array_equal(compute_gtao(z, n, cam, _settings(grid=2), 0.5).ao, default)
    for grid in (1, 3):
        other = compute_gtao(z, n, cam, _settings(grid=grid), 0.5).ao
        assert other.shape == default.shape and np.all((other >= 0) & (other <= 1))
        assert not np.array_equal(other, default)
        assert abs(float(other.mean()) - float(default.mean())) < 0.05   # the same occlusion


def test_sky_is_one_and_radius_under_a_pixel_is_exactly_one():
    z = np.full((32, 32), np.inf, np.float32)
    z[8:24, 8:24] = 2.0
    cam = _camera(32, 32, 30)
    ao = compute_gtao(z, None, cam, _settings(), 0.3).ao
    assert np.all(ao[~np.isfinite(z)] == 1.0)
    # R f / Z = 0.05 * 30 / 2 < 1 px everywhere: exactly 1
    ao = compute_gtao(z, None, cam, _settings(), 0.05).ao
    assert np.all(ao == 1.0)
    # all sky
    ao = compute_gtao(np.full((8, 8), np.inf, np.float32), None, _camera(8, 8, 8), _settings(),
                      1.0).ao
    assert np.all(ao == 1.0)


def test_finite_under_bad_normals_and_depth_sweep():
    rng = np.random.default_rng(3)
    h, w = 40, 48
    z = rng.uniform(0.5, 4.0, (h, w)).astype(np.float32)
    z[rng.random((h, w)) < 0.2] = np.inf
    z[0, 0] = np.nan
    z[1, 1] = -1.0
    z[2, 2] = 0.0
    n = rng.normal(size=(h, w, 3)).astype(np.float32)
    n[rng.random((h, w)) < 0.2] = 0.0
    n[rng.random((h, w)) < 0.1] = np.nan
    n[rng.random((h, w)) < 0.05] = np.inf
    n[3, 3] = [1e-30, 0, 0]
    cam = _camera(w, h, 40)
    for q in QUALITY_PRESETS:
        for normals in (n, None):
            res = compute_gtao(z, normals, cam, _settings(quality=q, bent_normals=True), 0.7)
            assert np.all(np.isfinite(res.ao)) and res.ao.min() >= 0.0 and res.ao.max() <= 1.0
            assert res.bent_normals is not None and np.all(np.isfinite(res.bent_normals))
    sky = ~(np.isfinite(z) & (np.nan_to_num(z, nan=-1.0) > 0))
    assert np.all(res.ao[sky] == 1.0)


def test_valid_rect_and_albedo_options():
    z, n, _, _ = _crease(32, 32, 20.0, 0.3)
    cam = _camera(32, 32, 20.0)
    a = compute_gtao(z, n, cam, _settings(), 0.5).ao
    b = compute_gtao(z, n, cam, _settings(), 0.5, valid_rect=(2, 2, 30, 30)).ao
    assert np.array_equal(a, b)          # overscan is sampled like any pixel
    with pytest.raises(ValueError):
        compute_gtao(z, n, cam, _settings(), 0.5, valid_rect=(5, 5, 4, 40))
    mb = multibounce(a, np.full((32, 32, 3), 0.8, np.float32))
    assert np.all(mb >= a - 1e-6) and mb.max() <= 1.0
    # a black albedo adds no interreflected light
    assert np.allclose(multibounce(a, np.zeros((32, 32), np.float32)), a, atol=1e-6)


def test_identical_at_one_and_two_threads():
    z, n, _, _ = _crease(64, 48, 40.0, 0.3)
    cam = _camera(64, 48, 40.0)
    st = _settings(bent_normals=True)
    with threads(1):
        r1 = compute_gtao(z, n, cam, st, 0.5)
    with threads(2):
        r2 = compute_gtao(z, n, cam, st, 0.5)
    assert np.array_equal(r1.ao, r2.ao)
    assert np.array_equal(r1.bent_normals, r2.bent_normals)


# ---- slow reference of the same estimator (no pyramid, full-resolution grid, constant slab) ----

def _ref_cdf(theta, gamma):
    """Cosine-weighted slice measure from gamma - pi/2 to theta, by numerical quadrature."""
    lo = gamma - math.pi / 2
    hi = min(theta, gamma + math.pi / 2)
    if hi <= lo:
        return 0.0
    t = np.linspace(lo, hi, 4001)
    dens = np.cos(t - gamma) * np.abs(np.sin(t))
    return float(np.sum((dens[1:] + dens[:-1]) * 0.5 * np.diff(t)))


def _reference_pyramid(z, n_levels):
    """Per level 1..n, per 2x2 block of the level below, the pixel (x, y) nearest the camera, the
    first in row-major order among equal depths (None: all sky), as the kernel's pyramid."""
    h, w = z.shape
    prev = [[(x, y) if np.isfinite(z[y, x]) else None for x in range(w)] for y in range(h)]
    levels = []
    for _ in range(n_levels):
        hp, wp = len(prev), len(prev[0])
        level = []
        for by in range((hp + 1) // 2):
            row = []
            for bx in range((wp + 1) // 2):
                best = None
                for yy in range(2 * by, min(2 * by + 2, hp)):
                    for xx in range(2 * bx, min(2 * bx + 2, wp)):
                        q = prev[yy][xx]
                        if q is not None and (best is None or z[q[1], q[0]] < z[best[1], best[0]]):
                            best = q
                row.append(best)
            level.append(row)
        levels.append(level)
        prev = level
    return levels


def _reference_ao(z, normals, f, cx, cy, radius, thickness, slices, steps, seed, n_levels=0,
                  rows=None):
    """``rows``: the rows computed (default all; the others are left at 1)."""
    h, w = z.shape
    pyramid = _reference_pyramid(z, n_levels)
    nb = K.NBITS
    bias = K.HORIZON_BIAS_RAD
    out = np.ones((h, w))
    shift = _py(pixel_random)(0, 0, 7, seed)

    def pos(i, j, zz):
        return np.array([(i + 0.5 - cx) / f * zz, -(j + 0.5 - cy) / f * zz, -zz])

    for y in range(h) if rows is None else rows:
        for x in range(w):
            zc = z[y, x]
            if not np.isfinite(zc) or radius * f < zc:
                continue
            search = min(radius * f / max(zc - radius, K.NEAR_DEPTH_FRACTION * zc), max(h, w))
            p = pos(x, y, zc)
            v = -p / np.linalg.norm(p)
            n = normals[y, x].astype(np.float64)
            n_slice = (_py(interleaved_gradient)(x, y) + shift) % 1.0
            n_step = _py(pixel_random)(x, y, 1, seed)
            acc = {"nk": 0.0, "dk": 0.0, "na": 0.0, "da": 0.0}
            for s in range(slices):
                phi = (s + n_slice) * math.pi / slices
                dsx, dsy = math.cos(phi), math.sin(phi)
                d3 = np.array([dsx, -dsy, 0.0])
                o = d3 - d3.dot(v) * v
                o /= np.linalg.norm(o)
                axis = np.cross(o, v)
                pn = n - n.dot(axis) * axis
                pn_len = np.linalg.norm(pn)
                gamma = min(max(math.atan2(pn.dot(o), pn.dot(v)), -math.pi / 2), math.pi / 2)
                total = _ref_cdf(gamma + math.pi / 2, gamma)
                if pn_len < 1e-6 or total < 1e-9:
                    continue
                wdir = -math.sin(gamma) * v + math.cos(gamma) * o
                bits = np.zeros(nb, bool)

                def angle(e):
                    c = np.clip(e.dot(n) / np.linalg.norm(e) / pn_len, -1.0, 1.0)
                    a = math.acos(c)
                    return gamma + (a if e.dot(wdir) >= 0 else -a)

                def mark(lo_t, hi_t):
                    lo_t = max(lo_t, gamma - math.pi / 2 + bias)
                    hi_t = min(hi_t, gamma + math.pi / 2 - bias)
                    if hi_t <= lo_t:
                        return
                    u0 = _ref_cdf(lo_t, gamma) / total
                    u1 = _ref_cdf(hi_t, gamma) / total
                    centres = (np.arange(nb) + 0.5) / nb
                    bits[(centres >= u0) & (centres <= u1)] = True

                min_h = K.DEPTH_NOISE_REL * zc

                def segment(a, b):
                    if ((a.dot(n) <= bias * np.linalg.norm(a) or a.dot(n) <= min_h)
                            and (b.dot(n) <= bias * np.linalg.norm(b) or b.dot(n) <= min_h)):
                        return
                    dvec = b - a
                    # points of a + s d, s in [0, 1], within the radius
                    qa, qb, qc = dvec.dot(dvec), 2 * a.dot(dvec), a.dot(a) - radius ** 2
                    disc = qb * qb - 4 * qa * qc
                    if qa <= 0 or disc <= 0:
                        return
                    s0 = max((-qb - math.sqrt(disc)) / (2 * qa), 0.0)
                    s1 = min((-qb + math.sqrt(disc)) / (2 * qa), 1.0)
                    if s1 <= s0:
                        return
                    t0, t1 = angle(a + s0 * dvec), angle(a + s1 * dvec)
                    lo_t, hi_t = min(t0, t1), max(t0, t1)
                    # a straight segment subtends less than pi: farther apart, it wraps behind P
                    if hi_t - lo_t > math.pi:
                        mark(hi_t, gamma + math.pi)
                        mark(gamma - math.pi, lo_t)
                    else:
                        mark(lo_t, hi_t)

                unknown = np.zeros(nb, bool)
                axis_v = np.cross(o, v)

                def mark_unknown(lo_a, hi_a):
                    # directions a in (lo_a, hi_a) (a = theta - gamma), wrapped into [-pi, pi]
                    centres = (np.arange(nb) + 0.5) / nb
                    grid = np.linspace(-math.pi / 2, math.pi / 2, 20001)
                    u = np.array([_ref_cdf(gamma + g, gamma) for g in grid[::200]]) / total
                    a_of_u = np.interp(centres, u, grid[::200])
                    rel = (a_of_u - lo_a) % (2 * math.pi)
                    unknown[rel < (hi_a - lo_a)] = True

                jit = (n_step + 0.6180339887498949 * s) % 1.0
                for side, sgn in ((0, 1.0), (1, -1.0)):
                    last = (x, y)
                    prev = None
                    for k in range(steps):
                        t = (k + jit) / steps
                        off = max(t * t * search, 1.0)
                        sx, sy = x + 0.5 + sgn * dsx * off, y + 0.5 + sgn * dsy * off
                        if not (0 <= sx < w and 0 <= sy < h):
                            ok = False
                            if prev is not None:
                                fq, zq, nq = prev
                                ex, ey = x + 0.5 + sgn * dsx * search, y + 0.5 + sgn * dsy * search
                                r = np.array([(ex - cx) / f, -(ey - cy) / f, -1.0])
                                den = nq.dot(r)
                                if den != 0:
                                    tr = nq.dot(fq + p) / den
                                    if 0 < tr < np.inf:
                                        segment(fq, tr * r - p)
                                        ok = True
                            if not ok:
                                # unknown: directions whose end point P + R w projects past the
                                # border (the plane through the eye, border point, slice axis)
                                tb = np.inf
                                for dd, lim, c0 in ((sgn * dsx, w, x + 0.5), (sgn * dsy, h, y + 0.5)):
                                    if dd > 1e-12:
                                        tb = min(tb, (lim - c0) / dd)
                                    elif dd < -1e-12:
                                        tb = min(tb, c0 / -dd)
                                bx, by = x + 0.5 + sgn * dsx * tb, y + 0.5 + sgn * dsy * tb
                                r = np.array([(bx - cx) / f, -(by - cy) / f, -1.0])
                                m = np.cross(r, axis_v)
                                if m.dot(p) < 0:
                                    m = -m
                                amp = math.hypot(m.dot(v), m.dot(o))
                                kap = -m.dot(p) / (radius * amp)
                                if kap > -1.0:
                                    ph = math.atan2(m.dot(o), m.dot(v)) - gamma
                                    ac = math.acos(min(kap, 1.0))
                                    mark_unknown(ph + ac, ph + 2 * math.pi - ac)
                            break
                        jx, jy = int(sx), int(sy)
                        # sparse steps read the pyramid level of their spacing
                        spacing = 2.0 * t * search / steps
                        lvl, thr = 0, 2.0 * K.MIP_SPACING_PX
                        while lvl < n_levels and spacing >= thr:
                            lvl, thr = lvl + 1, thr * 2.0
                        if lvl > 0:
                            q = pyramid[lvl - 1][jy >> lvl][jx >> lvl]
                            if q is None:
                                continue
                            jx, jy = q
                        if (jx, jy) == last or (jx, jy) == (x, y):
                            continue
                        last = (jx, jy)
                        zs = z[jy, jx]
                        if not np.isfinite(zs):
                            prev = None
                            continue
                        q = pos(jx, jy, zs)
                        fvec = q - p
                        u = q / zs
                        segment(fvec, fvec + thickness * u)
                        ns = normals[jy, jx].astype(np.float64)
                        if prev is not None and abs(zs - prev[1]) <= thickness:
                            segment(prev[0], fvec)
                        prev = (fvec, zs, ns)
                weight = pn_len * total
                acc["na"] += weight * (1 - bits.sum() / nb)
                acc["da"] += weight
                acc["nk"] += weight * (1 - (bits | unknown).sum() / nb)
                acc["dk"] += weight * (1 - (unknown & ~bits).sum() / nb)
            if acc["dk"] > 0.25 * acc["da"] and acc["dk"] > 0:
                out[y, x] = acc["nk"] / acc["dk"]
            elif acc["da"] > 0:
                out[y, x] = acc["na"] / acc["da"]
            out[y, x] = min(max(out[y, x], 0.0), 1.0)
    return out


def test_kernel_matches_slow_reference():
    w = h = 16
    f = 10.0
    z, n, _, _ = _crease(w, h, f, 0.3)
    z[0, 5] = np.inf                        # a sky hole
    cam = _camera(w, h, f)
    normals = np.array(n, np.float32)
    repair_normals(normals, z, f, cam.cx, cam.cy, np.empty((h, 2), np.int64))
    radius, thickness, slices, steps, seed = 0.6, 0.3, 3, 5, 11
    got = np.empty((h, w), np.float32)
    pyr = np.full((1, 8, 8), -1, np.int32)
    depth_thick = np.stack([z, np.full((h, w), thickness, np.float32)], -1)
    K.gtao_main(z, normals, depth_thick, pyr,
                K.gtao_constants(0, f, cam.cx, cam.cy, radius, thickness, slices, steps, 1,
                                 float(max(h, w)), 0.25, seed, False),
                got, np.empty((1, 1, 3), np.float32))
    want = _reference_ao(z, normals, f, cam.cx, cam.cy, radius, thickness, slices, steps, seed)
    diff = np.abs(got - want)
    # bit decisions at exact bit-centre ties may differ (quadrature vs closed-form CDF,
    # fastmath): one bit of one slice is at most ~1/32; nearly all pixels agree to 1e-4
    assert diff.max() < 0.05
    assert np.mean(diff < 1e-4) > 0.95
    assert np.any(want < 0.9)               # the scene really has occlusion


def test_kernel_with_pyramid_levels_matches_slow_reference():
    # a frame wide enough for the far steps to read pyramid levels 1 and 2, with sky holes
    w, h, f = 28, 24, 36.0
    z, n, _, _ = _crease(w, h, f, 0.25)
    z[3, 7] = z[3, 8] = np.inf
    z[12:14, 20:22] = np.inf                 # a whole level-1 block of sky
    cam = _camera(w, h, f)
    normals = np.array(n, np.float32)
    repair_normals(normals, z, f, cam.cx, cam.cy, np.empty((h, 2), np.int64))
    radius, thickness, slices, steps, seed, n_levels = 0.6, 0.3, 3, 4, 5, 2
    depth_thick = np.stack([z, np.full((h, w), thickness, np.float32)], -1)
    got = np.empty((h, w), np.float32)
    K.gtao_main(z, normals, depth_thick, K.build_min_pyramid(z, n_levels),
                K.gtao_constants(n_levels, f, cam.cx, cam.cy, radius, thickness, slices, steps, 1,
                                 float(max(h, w)), 0.25, seed, False),
                got, np.empty((1, 1, 3), np.float32))
    want = _reference_ao(z, normals, f, cam.cx, cam.cy, radius, thickness, slices, steps, seed,
                         n_levels)
    flat = _reference_ao(z, normals, f, cam.cx, cam.cy, radius, thickness, slices, steps, seed)
    diff = np.abs(got - want)
    assert diff.max() < 0.05
    assert np.mean(diff < 1e-4) > 0.95
    assert np.any(want < 0.9)
    assert np.mean(np.abs(flat - want) > 1e-3) > 0.05     # the levels change the answer


def _ridge(w, h, f, z0, height, width, floor_y=-1.0, pitch_deg=-40.0):
    """Camera pitched down over a floor y=floor_y with a Gaussian ridge along x at world z=z0
    (height * exp(-((z - z0) / width)^2)); rays marched, then bisected onto the surface."""
    p = math.radians(pitch_deg)
    c, s = math.cos(p), math.sin(p)
    dx, dy = _rays(w, h, f)
    wy, wz = c * dy + s, s * dy - c        # the ray (dx, dy, -1) in world space (y up)

    def above(t):                          # the ray's point at t is above the surface
        return wy * t - floor_y - height * np.exp(-((wz * t - z0) / width) ** 2) > 0

    ts = np.linspace(0.01, 20.0, 4000)
    hit = np.array([~above(t) for t in ts])          # (steps, h, w)
    k = np.argmax(hit, axis=0)
    found = hit.any(axis=0)
    lo, hi = ts[np.maximum(k - 1, 0)], ts[k]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        up = above(mid)
        lo, hi = np.where(up, mid, lo), np.where(up, hi, mid)
    t = 0.5 * (lo + hi)
    zw = wz * t
    slope = -2.0 * (zw - z0) / width ** 2 * height * np.exp(-((zw - z0) / width) ** 2)
    n_world = np.stack([np.zeros_like(t), np.ones_like(t), -slope], -1)
    n_world /= np.linalg.norm(n_world, axis=-1, keepdims=True)
    normals = np.stack([n_world[..., 0], c * n_world[..., 1] + s * n_world[..., 2],
                        -s * n_world[..., 1] + c * n_world[..., 2]], -1)
    depth = np.where(found, t, np.inf)     # the camera ray has z = -1 per unit t
    return depth.astype(np.float32), normals.astype(np.float32)


def test_kernel_matches_slow_reference_pixel_for_pixel_over_a_fin():
    # A thin fin on a floor seen from above, thin slabs, few steps. For a pixel on the floor
    # behind the fin (rows 0-3; the fin is rows 4-6), a step on the fin followed by one on the
    # floor beyond it (back on the tangent plane, within the thickness in depth) is joined,
    # and a step that leaves the frame extends the last sample's surface to the border; here
    # those segments mark bits nothing else marks. The kernel and the reference agree to
    # 0.002 on every pixel of rows 0-7 (two bit-centre ties over 1e-3), so a change in either
    # gate shows: 12 pixels move by over 0.004 (up to 0.024) when the join also needs the
    # current sample above the plane (in a search over 300 random ridges, this scene was the
    # only one it changed), 31 when the border extension forgets the last sample's height,
    # 38 with half the join's depth gate.
    w, h, f = 32, 24, 15.84
    z, n = _ridge(w, h, f, -1.355, 0.183, 0.033, pitch_deg=-56.7)
    assert np.isfinite(z).all()
    cam = _camera(w, h, f)
    normals = np.array(n, np.float32)
    repair_normals(normals, z, f, cam.cx, cam.cy, np.empty((h, 2), np.int64))
    radius, thickness, slices, steps, seed = 1.154, 0.066, 4, 5, 42
    depth_thick = np.stack([z, np.full((h, w), thickness, np.float32)], -1)
    got = np.empty((h, w), np.float32)
    K.gtao_main(z, normals, depth_thick, np.full((1, 8, 8), -1, np.int32),
                K.gtao_constants(0, f, cam.cx, cam.cy, radius, thickness, slices, steps, 1,
                                 float(max(h, w)), 0.25, seed, False),
                got, np.empty((1, 1, 3), np.float32))
    rows = range(0, 8)      # the floor behind the fin, the fin (the rest costs time only)
    want = _reference_ao(z, normals, f, cam.cx, cam.cy, radius, thickness, slices, steps, seed,
                         rows=rows)[rows]
    diff = np.abs(got[rows] - want)
    assert np.sum(diff > 4e-3) <= 2           # room for a tie or two
    assert diff.max() < 0.05
    assert np.mean(want < 0.9) > 0.3          # the fin occludes


def test_fast_acos_accuracy():
    x = np.linspace(-1.0, 1.0, 20001)
    got = np.array([K.fast_acos(v) for v in x])
    assert np.max(np.abs(got - np.arccos(x))) < 1e-4
    assert K.fast_acos(1.5) == 0.0 and abs(K.fast_acos(-1.5) - math.pi) < 1e-6


def test_thickness_map_thin_at_curved_silhouette_full_on_planes():
    # a sphere of radius 1 at depth 5 in front of sky, and a grazing plane
    w = h = 64
    f = 60.0
    dx, dy = _rays(w, h, f)
    d = np.stack([dx, dy, -np.ones_like(dx)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    c = np.array([0.0, 0.0, -5.0])
    b = d @ c
    disc = b * b - (c @ c - 1.0)
    t = np.where(disc > 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    pts = d * t[..., None]
    z = np.where(np.isfinite(t), -pts[..., 2], np.inf).astype(np.float32)
    with np.errstate(invalid="ignore"):
        n = np.where(np.isfinite(t)[..., None], pts - c, 0.0).astype(np.float32)
    packed = np.empty((h, w, 2), np.float32)
    K.thickness_map(z, n, f, w / 2, h / 2, 0.7, 1.0, packed)
    np.testing.assert_array_equal(packed[..., 0], z)    # the depth beside it
    out = packed[..., 1]
    centre = out[h // 2, w // 2]
    assert abs(centre - 0.7) < 1e-6                 # 2 r |n.u| = 2 > T at the centre
    fin = np.isfinite(z)
    facing = np.abs(np.sum(n * -d, -1))
    rim = fin & (facing < 0.2)
    assert rim.any() and np.all(out[rim] <= 2.0 * 0.2 * 1.05 + 1e-6)
    zp, npl = _tilted_plane(w, h, f, 80.0, 2.0)
    K.thickness_map(zp, npl, f, w / 2, h / 2, 0.7, 1.0, packed)
    assert np.allclose(packed[..., 1][np.isfinite(zp)], 0.7)


def test_border_without_surface_is_left_out_not_dark():
    # a floor patch touching the left border, sky elsewhere: the sides that leave the array
    # having seen no surface are unknown, so AO does not fade toward the border
    w, h = 48, 32
    z, n = _tilted_plane(w, h, 40.0, 70.0, 2.0)
    z[:, 20:] = np.inf
    ao = compute_gtao(z, n, _camera(w, h, 40.0), _settings(denoise=False), 1.5).ao
    assert ao[np.isfinite(z)].min() >= 0.99


@pytest.mark.parametrize("size", [(77, 101), (76, 100), (78, 99)])
def test_bent_normals_on_the_coarse_grid(size, monkeypatch):
    # divisor 3 forced: every pixel gets the nearest grid sample's bent normal (unit, facing
    # the camera on geometry), whatever the remainder of the size
    monkeypatch.setattr(gtao_mod, "HD_GRID_MIN_PIXELS", 0)
    h, w = size
    z, n, _, _ = _crease(w, h, 60.0, 0.3)
    res = compute_gtao(z, n, _camera(w, h, 60.0), _settings(bent_normals=True), 0.5)
    b = res.bent_normals
    assert b.shape == (h, w, 3) and b.dtype == np.float32
    length = np.linalg.norm(b, axis=-1)
    geo = np.isfinite(z)
    assert np.allclose(length[geo], 1.0, atol=1e-4)
    # interior pixels (not next to the sky) all come from geometry samples
    inner = geo.copy()
    inner[1:] &= geo[:-1]
    inner[:-1] &= geo[1:]
    inner[:, 1:] &= geo[:, :-1]
    inner[:, :-1] &= geo[:, 1:]
    assert np.all(b[inner][:, 2] > 0.0)


def test_prepared_normals_skip_the_repair_and_give_the_same_ao():
    """The pipeline passes normals prepare_normals already repaired: GTAO uses them as they
    are, and the AO equals the one from the raw normals (which GTAO repairs itself)."""
    from ssaopost.geometry.normals import prepare_normals

    h, w, f = 40, 48, 50.0
    z, n, _dist, _floor = _crease(w, h, f, wall_x=0.6)
    rng = np.random.default_rng(4)
    n = (n * rng.uniform(0.6, 1.0, size=(h, w, 1))).astype(np.float32)  # short normals
    n[5:9, 10:20] = 0.0                                                   # and missing ones
    n[20, 30] = np.nan
    cam = _camera(w, h, f)
    raw = compute_gtao(z, n, cam, _settings(), 0.5).ao
    with pytest.warns(Warning, match="rebuilt those from depth"):
        prepared = prepare_normals(n, z, cam)
    given = compute_gtao(z, prepared, cam, _settings(), 0.5, prepared_normals=True).ao
    np.testing.assert_allclose(given, raw, atol=1e-6)
    assert np.any(raw < 0.9)
    # the raw normals are not usable as prepared ones: the flag really skips the repair
    unrepaired = compute_gtao(z, n, cam, _settings(), 0.5, prepared_normals=True).ao
    assert not np.allclose(unrepaired, raw, atol=1e-3)


def test_frames_too_wide_for_the_packed_pyramid_coordinates_are_refused():
    # the pyramid's entries hold their pixel's column and row as float32 (exact below 2^24)
    wide = np.broadcast_to(np.float32(1.0), (1, 1 << 24))    # no memory behind it
    with pytest.raises(ValueError, match="pixels a side"):
        K.gtao_main(wide, None, None, [],
                    K.gtao_constants(0, 10.0, 0.0, 0.0, 1.0, 0.5, 2, 4, 1, 8.0, 0.25, 0, False),
                    np.empty((1, 1), np.float32), np.empty((1, 1, 3), np.float32))


_NOJIT_SCENE = """
import numpy as np
from ssaopost.ao.gtao import compute_gtao
from ssaopost.geometry.camera import Camera
from ssaopost.settings import AOSettings
w, h, f = 20, 14, 16.0
yy, xx = np.mgrid[0:h, 0:w]
z = (4.0 + 0.15 * yy).astype(np.float32)          # a ground receding upwards
z[3:8, 6:12] -= 0.5                               # a box standing out of it
z[0, :3] = np.inf                                 # some sky
cam = Camera(w, h, f, w / 2, h / 2, 50.0, 36.0)
r = compute_gtao(z, None, cam, AOSettings(method="gtao"), 2.0, confidence=True)
"""


def test_gtao_runs_as_python_without_the_jit(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the kernels as Python (the stages' reference-free views,
    _jit.borrowed, are then the arrays themselves): nearly the same AO and confidence as the
    compiled kernels on a tiny frame."""
    import os
    import subprocess
    import sys

    out = tmp_path / "nojit.npz"
    code = _NOJIT_SCENE + "np.savez(__import__('sys').argv[1], ao=r.ao, conf=r.confidence)\n"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1",
               PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(__file__))]
                                          + sys.path))
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, timeout=300)
    ref = np.load(out)
    scope: dict = {}
    exec(_NOJIT_SCENE, scope)
    r = scope["r"]
    assert r.ao.min() < 0.9                       # the box occludes the ground
    assert np.mean(np.abs(r.ao - ref["ao"]) > 1e-4) < 0.05
    assert np.mean(np.abs(r.confidence - ref["conf"]) > 1e-4) < 0.05
