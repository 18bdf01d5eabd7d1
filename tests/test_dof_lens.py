"""Tests of the layered thin-lens DOF (method 'lens'): invariants, a brute-force thin-lens truth,
a slow numpy reference of the same estimator, thread determinism and non-finite sweeps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ssaopost._kernels._jit import threads
from ssaopost.dof.lens import (
    FILL_FULL_COVERAGE,
    RADIUS_STEPS_PER_PX,
    _far_edges,
    apply_lens_dof,
    level0_radius_map,
    own_pixel_radius,
    span_tables,
)
from ssaopost.errors import SsaoPostWarning
from ssaopost.settings import DOFSettings


def lens(**kw):
    return DOFSettings(method="lens", **kw)


def texture(h, w, seed=0, c=3):
    return np.random.default_rng(seed).random((h, w, c)).astype(np.float32)


def depth_like(coc):
    return np.full(coc.shape, 2.0, dtype=np.float32)


# ------------------------------------------------------------------------------------------
# brute-force thin lens of a two-layer scene (bar in front of a wall), pinhole coordinates:
# a lens point u in the unit disc sees depth Z at q = p - u * c(Z) / 2.
# ------------------------------------------------------------------------------------------

BAR = np.array([2.0, 1.5, 0.2])


def wall(x, y):
    return np.stack([0.5 + 0.4 * np.sin(x * 0.35) * np.cos(y * 0.23),
                     0.5 + 0.4 * ((np.floor(x / 6) + np.floor(y / 6)) % 2 - 0.5),
                     0.3 + 0.2 * np.sin((x + y) * 0.15)], -1)


def bar_scene(h, w, x0, x1, c_bar, c_wall, n_lens=1024, bar=BAR, wall_fn=wall):
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    is_bar = (xs >= x0) & (xs < x1)
    pin = np.where(is_bar[..., None], bar, wall_fn(xs, ys)).astype(np.float32)
    coc = np.where(is_bar, c_bar, c_wall).astype(np.float32)
    k = np.arange(n_lens) + 0.5
    rr = np.sqrt(k / n_lens)
    th = k * math.pi * (3 - math.sqrt(5))
    truth = np.zeros((h, w, 3))
    for ux, uy in zip(rr * np.cos(th), rr * np.sin(th)):
        qx = xs - ux * c_bar / 2
        hit = (qx >= x0) & (qx < x1)
        truth += np.where(hit[..., None], bar, wall_fn(xs - ux * c_wall / 2, ys - uy * c_wall / 2))
    return pin, coc, truth / n_lens


def psnr(a, b):
    return 10 * np.log10(1.0 / np.mean((np.asarray(a, np.float64) - b) ** 2))


# ------------------------------------------------------------------------------------------
# invariants
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [0.37, 1e5])
def test_constant_image_unchanged(value):
    rng = np.random.default_rng(1)
    coc = rng.uniform(-30, 30, (48, 64)).astype(np.float32)
    coc[:, :20] = rng.uniform(-3, 3, (48, 20))
    img = np.full((48, 64, 4), value, dtype=np.float32)
    img[..., 3] = 1.0
    out = apply_lens_dof(img, depth_like(coc), coc, lens(lens_base_coc_px=4.0))
    assert out.shape == img.shape and out.dtype == np.float32
    np.testing.assert_allclose(out[..., :3], value, rtol=1e-5)
    np.testing.assert_allclose(out[..., 3], 1.0, rtol=1e-5)


def test_constant_wide_hdr_row_stays_constant():
    """Prefix sums over a long row: float64 keeps 1e5 constant to 1e-5 relative."""
    w = 8192
    img = np.full((3, w, 3), 1e5, dtype=np.float32)
    coc = np.full((3, w), 7.0, dtype=np.float32)
    coc[:, ::3] = -5.0
    out = apply_lens_dof(img, depth_like(coc), coc, lens())
    np.testing.assert_allclose(out, 1e5, rtol=1e-5)


def test_in_focus_frame_is_copied():
    img = texture(40, 50, c=4)
    coc = np.random.default_rng(2).uniform(-0.49, 0.49, (40, 50)).astype(np.float32)
    before = img.copy(), coc.copy()
    out = apply_lens_dof(img, depth_like(coc), coc, lens())
    np.testing.assert_array_equal(out, img)
    assert out is not img
    np.testing.assert_array_equal(img, before[0])
    np.testing.assert_array_equal(coc, before[1])


def test_sharp_pixels_are_copied_when_nothing_spreads_over_them():
    img = texture(40, 60)
    coc = np.zeros((40, 60), np.float32)
    coc[:, 45:] = 6.0                        # a blurred far region on the right
    out = apply_lens_dof(img, depth_like(coc), coc, lens())
    np.testing.assert_allclose(out[:, :40], img[:, :40], rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("c0", [3.0, -5.0, 9.0, -22.0, 40.0])
def test_energy_preserved_uniform_coc(c0):
    img = texture(96, 96, seed=3)
    coc = np.full((96, 96), c0, np.float32)
    out = apply_lens_dof(img, depth_like(coc), coc, lens())
    b = int(abs(c0)) // 2 + 2
    inner = (slice(b, 96 - b), slice(b, 96 - b))
    assert abs(out[inner].mean() / img[inner].mean() - 1.0) < 0.01
    assert np.isfinite(out).all()


@pytest.mark.parametrize("c0", [9.0, -22.0, 30.0, -34.0])
def test_hdr_highlight_keeps_its_energy(c0):
    img = np.zeros((96, 96, 3), np.float32)
    img[48, 47] = 1e5
    coc = np.full((96, 96), c0, np.float32)
    out = apply_lens_dof(img, depth_like(coc), coc, lens(lens_base_coc_px=4.0))
    # the bokeh stays clear of the borders, whose coverage is renormalised
    assert abs(out.sum() / img.sum() - 1.0) < 0.01
    ys, xs = np.mgrid[0:96, 0:96]
    wsum = out.sum(-1)
    cy, cx = (wsum * ys).sum() / wsum.sum(), (wsum * xs).sum() / wsum.sum()
    assert abs(cy - 48) < 0.6 and abs(cx - 47) < 0.6        # coarse levels keep the centroid


def test_input_arrays_not_modified():
    img = texture(32, 32, c=4)
    img[..., 3] = np.linspace(0, 1, 32)[None, :]
    coc = np.random.default_rng(4).uniform(-9, 9, (32, 32)).astype(np.float32)
    depth = depth_like(coc)
    copies = img.copy(), coc.copy(), depth.copy()
    out = apply_lens_dof(img, depth, coc, lens(lens_base_coc_px=3.0))
    for a, b in zip((img, coc, depth), copies):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(out).all() and out.shape == img.shape


# ------------------------------------------------------------------------------------------
# occlusion: foreground silhouette grows, sharp foreground does not bleed
# ------------------------------------------------------------------------------------------

def test_blurred_foreground_grows_over_sharp_background():
    h, w, x0, x1 = 48, 72, 30.0, 38.0
    pin, coc, truth = bar_scene(h, w, x0, x1, c_bar=-12.0, c_wall=0.0)
    out = apply_lens_dof(pin, depth_like(coc), coc, lens())
    # pixels 1..4 px outside the bar's silhouette get bar colour (blue is low in the bar)
    for x in (26, 28, 39, 41):
        bar_share = (out[10:-10, x, 0] - pin[10:-10, x, 0]) / (BAR[0] - pin[10:-10, x, 0])
        assert bar_share.min() > 0.05, x
    inner = (slice(8, -8), slice(8, -8))
    assert psnr(out[inner], truth[inner]) > 32.0
    assert psnr(out[inner], truth[inner]) > psnr(pin[inner], truth[inner]) + 12.0


def test_sharp_foreground_does_not_bleed_into_blurred_background():
    h, w, x0, x1 = 40, 64, 28.0, 36.0
    red = np.array([1.0, 0.0, 0.0])

    def wall_no_red(x, y):
        return np.stack([0 * x, 0.5 + 0.4 * np.sin(x * 0.5), 0.5 + 0.3 * np.cos(y * 0.4)], -1)

    pin, coc, truth = bar_scene(h, w, x0, x1, c_bar=0.0, c_wall=10.0, bar=red, wall_fn=wall_no_red)
    out = apply_lens_dof(pin, depth_like(coc), coc, lens())
    outside = np.ones(w, bool)
    outside[28:36] = False
    assert np.abs(out[:, outside, 0]).max() < 1e-6          # no red outside the bar
    np.testing.assert_allclose(out[:, 28:36], pin[:, 28:36], atol=1e-6)  # bar stays sharp
    inner = (slice(8, -8), slice(8, -8))
    # the wall hidden behind the bar is extrapolated from its visible side: ~32 dB
    assert psnr(out[inner], truth[inner]) > 30.0


def test_sharp_object_against_the_sky_keeps_its_anti_aliased_rim():
    """The rim pixels of a sharp object against a blurred (smooth) sky hold half object, half
    sky under the sky's depth: the thin lens keeps them (the sky behind is uniform), and so
    must the DOF (they were blurred away as sky)."""
    h, w = 40, 48
    img = np.full((h, w, 3), 0.6, np.float32)
    depth = np.full((h, w), np.inf, np.float32)
    coc = np.full((h, w), 20.0, np.float32)
    img[10:30, 12:36] = (0.8, 0.2, 0.1)
    depth[10:30, 12:36] = 2.0
    coc[10:30, 12:36] = 0.1
    img[10:30, 11] = img[10:30, 36] = (0.7, 0.4, 0.35)   # rims: half object, half sky
    out = apply_lens_dof(img, depth, coc, lens())
    np.testing.assert_allclose(out, img, atol=1e-5)


@pytest.mark.parametrize("far_coc", [4.0, 12.0, 30.0])
def test_transparent_film_keeps_the_anti_aliased_rim_of_a_sharp_object(far_coc):
    """A sharp object on an empty transparent film: its anti-aliased rim pixels (alpha 0.5,
    the empty background's depth at their centre) are all object; the thin lens leaves the
    frame as it is (nothing behind to blur), and so must the DOF (the rim was blurred away)."""
    h, w = 40, 48
    img = np.zeros((h, w, 4), np.float32)
    coc = np.full((h, w), far_coc, np.float32)
    img[10:30, 12:36] = (0.8, 0.5, 0.2, 1.0)
    coc[10:30, 12:36] = 0.1
    for sl in ((slice(9, 10), slice(12, 36)), (slice(30, 31), slice(12, 36)),
               (slice(10, 30), slice(11, 12)), (slice(10, 30), slice(36, 37))):
        img[sl] = (0.4, 0.25, 0.1, 0.5)             # rim: half object, half empty film
    out = apply_lens_dof(img, depth_like(coc), coc, lens())
    np.testing.assert_allclose(out, img, atol=1e-5)


# ------------------------------------------------------------------------------------------
# bokeh shape
# ------------------------------------------------------------------------------------------

def polygon_inside(px, py, blades, rot_deg, radius, flip):
    """Signed distance-ish test: >0 inside the polygon (image y down), in px. Cycles' blade
    convention: vertices at rotation + pi / blades + 2 pi k / blades (an edge faces rotation)."""
    ang = math.radians(rot_deg) + math.pi * (1 + 2 * np.arange(blades)) / blades
    vx, vy = radius * np.cos(ang), -radius * np.sin(ang)
    if flip:
        vx, vy = -vx, -vy
    d = np.full(px.shape, np.inf)
    for i in range(blades):
        ax, ay, bx, by = vx[i], vy[i], vx[(i + 1) % blades], vy[(i + 1) % blades]
        nx, ny = by - ay, -(bx - ax)                     # outward normal for CCW-on-screen order
        nlen = math.hypot(nx, ny)
        nx, ny = nx / nlen, ny / nlen
        cx, cy = 0.0, 0.0
        if (cx - ax) * nx + (cy - ay) * ny > 0:          # make it point outwards
            nx, ny = -nx, -ny
        d = np.minimum(d, -((px - ax) * nx + (py - ay) * ny))
    return d


@pytest.mark.parametrize("blades,rot,sign", [(0, 0.0, 1), (5, 10.0, 1), (3, 0.0, 1), (3, 0.0, -1),
                                             (6, 30.0, -1)])
def test_bokeh_support_is_the_aperture(blades, rot, sign):
    n, cx, diameter = 57, 28, 24.0
    img = np.full((n, n, 3), 0.0, np.float32)
    img[cx, cx] = 1000.0
    coc = np.full((n, n), sign * diameter, np.float32)
    out = apply_lens_dof(img, depth_like(coc), coc,
                         lens(blades=blades, blade_rotation_deg=rot, lens_base_coc_px=32.0))[..., 0]
    np.testing.assert_allclose(out.sum(), 1000.0, rtol=1e-4)     # energy of the highlight
    ys, xs = np.mgrid[0:n, 0:n] - cx
    if blades == 0:
        d = diameter / 2 - np.hypot(xs, ys)
    else:
        d = polygon_inside(xs.astype(float), ys.astype(float), blades, rot, diameter / 2, sign < 0)
    peak = out.max()
    assert out[d > 1.0].min() > 0.5 * peak           # flat inside
    assert out[d < -1.5].max() < 1e-6 * peak         # nothing outside (rows are spans: 1 px AA)


@pytest.mark.parametrize("c", [1.25, 1.5, 2.0, 3.0, 4.0, -4.0, 8.0])
def test_small_discs_keep_the_thin_lens_variance(c):
    """A pinhole pixel already holds its own footprint: a defocused point spreads with about
    the disc's variance r^2 / 4 per axis (r = |c| / 2; within 0.05 px^2, the rows' and spans'
    quantisation), not that plus the 1/12 px^2 of the span scatter's box (which blurred
    near-sharp frames, refscene interior, beyond the thin lens)."""
    n = 21
    img = np.zeros((n, n, 3), np.float32)
    img[n // 2, n // 2] = 1.0
    coc = np.full((n, n), c, np.float32)
    out = apply_lens_dof(img, depth_like(coc), coc, lens())[..., 0].astype(np.float64)
    d = np.arange(n) - n // 2
    assert out.sum() == pytest.approx(1.0, rel=1e-5)
    var = np.mean([(out.sum(axis=1 - axis) * d ** 2).sum() for axis in (0, 1)])
    assert abs(var - c * c / 16) < 0.05, (var, c * c / 16)


ISOLATED_COCS = (10.0, 14.0, 20.0, 28.0, 40.0, 52.0, 66.0)


@pytest.mark.parametrize("blades", [0, 6])
def test_isolated_highlights_are_uniform_apertures_at_any_blur(blades):
    """Single pixels of value 50 on black tiles behind the focus, one tile per CoC (10-66 px,
    most of them scattered on the pyramid's coarse levels by default): each bokeh is the
    aperture, a uniform disc or polygon. At least 95 % of its light lies within 1.1 times its
    circumradius (+1 px), at most 55 % within 0.7 times its inscribed radius (a uniform shape
    has 44-49 % there; a soft blob keeps far more near its centre), and it keeps its light to
    2 % (the issue's figures)."""
    tile = 96
    n = len(ISOLATED_COCS)
    img = np.zeros((tile, tile * n, 3), np.float32)
    coc = np.zeros((tile, tile * n), np.float32)
    for i, c in enumerate(ISOLATED_COCS):
        coc[:, i * tile:(i + 1) * tile] = c
        img[tile // 2, i * tile + tile // 2] = 50.0
    out = apply_lens_dof(img, depth_like(coc), coc,
                         lens(blades=blades, blade_rotation_deg=15.0)).astype(np.float64)
    ys, xs = np.mgrid[0:tile, 0:tile] - tile // 2
    dist = np.hypot(xs, ys)
    inscribed = math.cos(math.pi / blades) if blades else 1.0
    for i, c in enumerate(ISOLATED_COCS):
        part = out[:, i * tile:(i + 1) * tile].sum(axis=2)
        total = part.sum()
        outer = part[dist <= 1.1 * c / 2 + 1.0].sum() / total
        inner = part[dist <= 0.7 * inscribed * c / 2].sum() / total
        assert abs(total / 150.0 - 1.0) < 0.02, (c, total)
        assert outer >= 0.95, (c, outer)
        assert inner <= 0.55, (c, inner)


# ------------------------------------------------------------------------------------------
# determinism, reference, robustness
# ------------------------------------------------------------------------------------------

def test_identical_at_one_and_two_threads():
    img = texture(64, 80, seed=5, c=4)
    coc = np.random.default_rng(6).uniform(-25, 25, (64, 80)).astype(np.float32)
    coc[20:40] = 0.2
    with threads(1):
        a = apply_lens_dof(img, depth_like(coc), coc, lens(lens_base_coc_px=3.0))
    with threads(2):
        b = apply_lens_dof(img, depth_like(coc), coc, lens(lens_base_coc_px=3.0))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("budget", [0.5, 0.05])
def test_highlights_identical_at_one_and_two_threads_and_keep_energy(monkeypatch, budget):
    """Sparse bright pixels on a dim texture, CoCs up to 40 px: the highlights (all of them,
    or with a small span budget only the highest ratios) go to full resolution; the frame is
    the same at any thread count and keeps its light."""
    import ssaopost.dof.lens as dl

    monkeypatch.setattr(dl, "HIGHLIGHT_SPAN_BUDGET", budget)
    rng = np.random.default_rng(11)
    img = 0.05 * texture(96, 128, seed=12)
    img[rng.integers(20, 76, 40), rng.integers(20, 108, 40)] = rng.uniform(5, 60, (40, 1))
    coc = np.full((96, 128), 30.0, np.float32)
    coc[:, :40] = rng.uniform(12, 40, (96, 40))
    with threads(1):
        a = apply_lens_dof(img, depth_like(coc), coc, lens())
    with threads(2):
        b = apply_lens_dof(img, depth_like(coc), coc, lens())
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a.sum(), img.sum(), rtol=0.02)


def test_levels_side_by_side_or_in_turn_give_the_same_frame(monkeypatch):
    """Small frames compute the pyramid levels and the full-resolution sources as parallel
    tasks, large ones one after the other in row bands: the same result either way."""
    import ssaopost.dof.lens as dl

    img = texture(48, 70, seed=8, c=3)
    coc = np.random.default_rng(9).uniform(-30, 30, (48, 70)).astype(np.float32)
    s = lens(lens_base_coc_px=3.0)
    from ssaopost._kernels import _jit

    with threads(2):
        side_by_side = apply_lens_dof(img, depth_like(coc), coc, s)
        monkeypatch.setattr(dl, "TASK_PARALLEL_MAX_PIXELS", 0)
        monkeypatch.setattr(_jit, "MIN_PARALLEL_ELEMENTS", 0)   # every pass in row bands
        in_turn = apply_lens_dof(img, depth_like(coc), coc, s)
    np.testing.assert_array_equal(side_by_side, in_turn)


def test_quantised_radius_is_clamped_before_the_integer_conversion():
    from ssaopost._kernels import dof_lens as kd

    nq = 200
    for r in (0.0, 0.01, 0.5, 1.0, 3.21, 6.2, 6.25, 100.0):
        expected = min(max(int(r * 32.0 + 0.5), 1), nq - 1)
        assert kd.quantise_radius(r, 32.0, nq) == expected
    for r in (2.0 ** 58, 1e18, 1e300, math.inf, math.nan):   # int() would overflow
        assert kd.quantise_radius(r, 32.0, nq) == nq - 1


def _bilinear_half(img, y, x):
    hc, wc = img.shape[:2]
    v, u = (y + 0.5) * 0.5 - 0.5, (x + 0.5) * 0.5 - 0.5
    y0, x0 = math.floor(v), math.floor(u)
    fy, fx = v - y0, u - x0
    ya, yb = min(max(y0, 0), hc - 1), min(max(y0 + 1, 0), hc - 1)
    xa, xb = min(max(x0, 0), wc - 1), min(max(x0 + 1, 0), wc - 1)
    return ((1 - fy) * ((1 - fx) * img[ya, xa] + fx * img[ya, xb])
            + fy * ((1 - fx) * img[yb, xa] + fx * img[yb, xb]))


def reference_dilate(color, coc, sky=None):
    """Slow python version of the foreground's growth over anti-aliased silhouette pixels
    (ssaopost._kernels.dof_lens.dilate_foreground); sky: bool (H, W) or None."""
    from ssaopost._kernels.dof_lens import EDGE_JUMP_FRACTION, EDGE_JUMP_MIN_PX, EDGE_NEAR_SHARE

    def jump(back, front):
        return back - front > max(EDGE_JUMP_MIN_PX, EDGE_JUMP_FRACTION * max(abs(back), abs(front)))

    h, w, nch = color.shape
    col = color.astype(np.float64)
    out = coc.copy()
    for y in range(h):
        for x in range(w):
            c = float(coc[y, x])
            best, by, bx = c, 0, 0
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    yy, xx = y + dy, x + dx
                    if (dy or dx) and 0 <= yy < h and 0 <= xx < w:
                        cn = float(coc[yy, xx])
                        if cn < best and jump(c, cn):
                            best, by, bx = cn, dy, dx
            if best == c:
                continue
            yo, xo = y - by, x - bx
            adopt = False
            if 0 <= yo < h and 0 <= xo < w and jump(float(coc[yo, xo]), best):
                b, f, p = col[yo, xo], col[y + by, x + bx], col[y, x]
                if nch == 4 and p[3] < 1 and not b.any():
                    adopt = True
                elif sky is not None and sky[y, x] and sky[yo, xo]:
                    adopt = True
                elif best <= -0.5 and c > -0.5:
                    den = ((f - b) ** 2).sum()
                    adopt = den > 1e-12 and ((p - b) * (f - b)).sum() >= EDGE_NEAR_SHARE * den
            if adopt:
                out[y, x] = best
    return out


def test_foreground_growth_matches_the_python_reference():
    rng = np.random.default_rng(21)
    img = rng.random((24, 30, 4)).astype(np.float32)
    img[rng.random((24, 30)) < 0.3] = 0.0               # empty film here and there
    img[..., 3] = np.where(img[..., 3] > 0.5, 1.0, img[..., 3])
    coc = rng.choice([-12.0, -3.0, -0.7, 0.0, 0.3, 2.0, 9.0, 20.0], (24, 30)).astype(np.float32)
    from ssaopost._kernels import dof_lens as kd

    far = np.abs(coc)                                      # no near field: the sky case
    sky = (rng.random((24, 30)) < 0.5) & (far > 5)
    for c, mask in ((coc, None), (coc, sky), (far, sky)):
        got = np.empty_like(c)
        stats = np.empty((24, 2))
        arg = np.zeros((0, 0), np.uint8) if mask is None else mask.astype(np.uint8)
        kd.dilate_foreground(img, c, arg, got, stats)
        ref = reference_dilate(img, c, mask)
        assert (ref != c).sum() > 10                      # the cases are exercised
        np.testing.assert_array_equal(got, ref)
        np.testing.assert_allclose(stats[:, 0], np.abs(ref).max(axis=1))
        np.testing.assert_allclose(stats[:, 1], ref.max(axis=1))


def reference_lens_dof(color, coc, settings):
    """Slow numpy/python version of the same estimator (single pyramid level: every CoC under
    2 base, whose discs the tables cover)."""
    coc = reference_dilate(color, coc)
    h, w, nchan = color.shape
    base = settings.lens_base_coc_px
    assert np.abs(coc).max() < 2.0 * base
    rmax, nq, lut_off, lut_len, _reach, lut_area = span_tables(settings.blades,
                                                               settings.blade_rotation_deg, base)
    q_map = level0_radius_map(settings.blades, settings.blade_rotation_deg, base)
    edges = _far_edges(float(coc.max()), settings.lens_far_layers)
    nk = 3 + len(edges)
    layers = np.zeros((nk, h, w, nchan + 1))
    px = np.arange(w)
    for y in range(h):
        for x in range(w):
            c = float(coc[y, x])
            val = np.append(color[y, x].astype(np.float64), 1.0)
            if abs(c) < 0.5:
                layers[1, y, x] += val
                continue
            k = 0 if c <= -0.5 else 2 + int(sum(c >= e for e in edges))
            shape = 1 if k == 0 else 0
            q = min(max(int(abs(c) / 2 * RADIUS_STEPS_PER_PX + 0.5), 1), nq - 1)
            q = q_map[q]                                # the variance match (box taken out)
            val = val / lut_area[shape, q]
            for dy in range(-rmax, rmax + 1):
                yy = y + dy
                yy = -1 - yy if yy < 0 else (2 * h - 1 - yy if yy >= h else yy)   # mirror
                if not 0 <= yy < h or lut_len[shape, q, dy + rmax] <= 0:
                    continue
                a = x + lut_off[shape, q, dy + rmax]
                b = a + lut_len[shape, q, dy + rmax]
                spans = [(a, b)]
                if a < 0:
                    spans.append((-min(b, 0.0), -a))
                if b > w:
                    spans.append((2 * w - b, 2 * w - max(a, w)))
                for sa, sb in spans:
                    cover = np.clip(np.minimum(sb, px + 1) - np.maximum(sa, px), 0, None)
                    layers[k, yy] += cover[:, None] * val[None, :]
    a_near = layers[0, ..., nchan]
    near = layers[0, ..., :nchan] / np.maximum(a_near, 1.0)[..., None]
    tn = 1 - np.minimum(a_near, 1.0)
    prem = np.zeros((h, w, nchan))
    trans = np.ones((h, w))
    for k in range(1, nk):
        ak = layers[k, ..., nchan]
        ac = np.minimum(ak, 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            sk = np.where(ak > 1e-12, trans * ac / ak, 0.0)
        prem += layers[k, ..., :nchan] * sk[..., None]
        trans = trans * np.where(ak > 1e-12, 1 - ac, 1.0)
    cov = 1 - trans
    wgt = np.where(cov > 1e-9, np.minimum(cov / FILL_FULL_COVERAGE, 1.0), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        bgp = np.where(cov[..., None] > 1e-9, prem * (wgt / cov)[..., None], 0.0)
    # push-pull
    ps, ws = [bgp], [wgt]
    while ps[-1].shape[0] > 1 or ps[-1].shape[1] > 1:
        p, wt = ps[-1], ws[-1]
        hc, wc = -(-p.shape[0] // 2), -(-p.shape[1] // 2)
        pc, wcn = np.zeros((hc, wc, nchan)), np.zeros((hc, wc))
        for yy in range(p.shape[0]):
            for xx in range(p.shape[1]):
                pc[yy // 2, xx // 2] += p[yy, xx]
                wcn[yy // 2, xx // 2] += wt[yy, xx]
        sc = np.where(wcn > 1, 1 / np.maximum(wcn, 1e-30), 1.0)
        ps.append(pc * sc[..., None])
        ws.append(wcn * sc)
    filled = ps[-1] / ws[-1][..., None]
    for lev in range(len(ps) - 2, -1, -1):
        p, wt = ps[lev], ws[lev]
        nxt = p.copy()
        for yy in range(p.shape[0]):
            for xx in range(p.shape[1]):
                if wt[yy, xx] < 1:
                    nxt[yy, xx] += (1 - wt[yy, xx]) * _bilinear_half(filled, yy, xx)
        filled = nxt
    return near + tn[..., None] * filled


@pytest.mark.parametrize("base", [8.0, 4.0])   # 4: CoCs above base, under 2 base (one level)
@pytest.mark.parametrize("blades", [0, 5])
def test_kernel_matches_numpy_reference(blades, base):
    rng = np.random.default_rng(7)
    img = (rng.random((16, 16, 3)) * 2 - 0.2).astype(np.float32)
    coc = rng.uniform(-7, 7, (16, 16)).astype(np.float32)
    coc[4:9, 3:12] = -7.5                  # a near block over the rest
    coc[10:, :] = rng.uniform(-0.4, 0.4, (6, 16))
    s = lens(lens_base_coc_px=base, lens_far_layers=2, blades=blades, blade_rotation_deg=12.0)
    out = apply_lens_dof(img, depth_like(coc), coc, s)
    ref = reference_lens_dof(img, coc, s)
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("blades", [0, 5])
def test_own_pixel_discs_match_the_numpy_reference(blades):
    """Pixels whose disc lies inside their own pixel (|c| 0.5-1.03 px) are added to their
    layer directly instead of as spans: same result as the reference's spans, near and far
    among larger discs."""
    rng = np.random.default_rng(11)
    img = (rng.random((20, 18, 3)) * 3).astype(np.float32)
    sign = np.where(rng.random((20, 18)) < 0.5, -1.0, 1.0)
    coc = (sign * rng.uniform(0.5, 1.1, (20, 18))).astype(np.float32)
    coc[::4, ::3] = rng.uniform(-6, 6, coc[::4, ::3].shape)
    s = lens(lens_base_coc_px=4.0, lens_far_layers=2, blades=blades, blade_rotation_deg=30.0)
    out = apply_lens_dof(img, depth_like(coc), coc, s)
    np.testing.assert_allclose(out, reference_lens_dof(img, coc, s), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("base", [1.0, 1.01, 1.5, 6.0])
@pytest.mark.parametrize("blades", [0, 5, 6])
def test_own_pixel_radius_is_inside_the_pixel_and_on_level_0(blades, base):
    from ssaopost._kernels import dof_lens as kd

    rmax, nq, off, length, reach, _area = span_tables(blades, 17.0, base)
    q_self = own_pixel_radius(off, length, reach, rmax, base)
    assert q_self >= 1
    for q in range(1, q_self + 1):       # one band, the span within the pixel
        assert (reach[:, q] == 0).all()
        assert (off[:, q, rmax] >= 0).all() and (off[:, q, rmax] + length[:, q, rmax] <= 1).all()
    nxt = q_self + 1
    if base >= 1.1:                      # not capped by the base: the next radius leaves it
        assert (reach[:, nxt] > 0).any() or (off[:, nxt, rmax] < 0).any()
    # every CoC quantised to at most q_self stays on level 0 with its whole weight
    a = np.arange(0.5, 2.5, 1.0 / 4096, dtype=np.float32)
    for c in a:
        if kd.quantise_radius(0.5 * float(c), float(RADIUS_STEPS_PER_PX), nq) <= q_self:
            assert kd.level_split(float(c), base, 5) == (0, 0.0)


def test_level_split_is_a_continuous_partition_within_each_levels_range():
    from ssaopost._kernels import dof_lens as kd
    base, nlev, blend = 6.0, 7, kd.LEVEL_BLEND_OCTAVES
    cocs = np.geomspace(0.5, base * 2 ** (nlev - 1) * 0.999, 20001)
    weights = np.zeros((cocs.size, nlev))
    for i, a in enumerate(cocs):
        l0, f = kd.level_split(a, base, nlev)
        assert 0.0 <= f <= 1.0
        weights[i, l0] += 1.0 - f
        if f > 0:
            weights[i, l0 + 1] += f
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-12)
    assert np.abs(np.diff(weights, axis=0)).max() < 0.01        # no jumps between levels
    for lev in range(1, nlev):
        held = cocs[weights[:, lev] > 0] / 2 ** lev                # in the level's own pixels
        assert held.min() >= base / 2 * 0.999 and held.max() <= base * 2 ** blend * 1.001


def _naive_level_splat(color, coc, lev0, levf, far_edges, level, nk, margin=0):
    """Tent splat of every pixel's share of ``level`` onto the 2^level grid, pixel by pixel;
    with a margin, the grid holds ``margin`` more cells past the right and bottom edges and
    the frame is mirrored about those edges to fill them."""
    s = 1 << level
    h0, w0 = coc.shape
    hl, wl = -(-h0 // s) + margin, -(-w0 // s) + margin
    if margin:
        ph, pw = hl * s - h0, wl * s - w0
        color = np.pad(color, ((0, ph), (0, pw), (0, 0)), mode="symmetric")
        coc, lev0, levf = (np.pad(a, ((0, ph), (0, pw)), mode="symmetric")
                           for a in (coc, lev0, levf))
    h, w, nchan = color.shape
    acc = np.zeros((nk, hl, wl, nchan + 1))
    coc_acc = np.zeros((nk, hl, wl))

    def taps(i, n):
        v = (i + 0.5) / s - 0.5
        f = v - math.floor(v)
        lo, hi = min(max(math.floor(v), 0), n - 1), min(max(math.floor(v) + 1, 0), n - 1)
        return [(lo, 1.0 - f), (hi, f)]
    for y in range(h):
        for x in range(w):
            l0, f = int(lev0[y, x]), float(levf[y, x])
            wt = 1.0 - f if l0 == level else (f if l0 >= 0 and l0 + 1 == level else 0.0)
            if wt <= 0.0:
                continue
            c = float(coc[y, x])
            k = 0 if c <= -0.5 else (1 if c < 0.5 else 2 + int(sum(c >= e for e in far_edges)))
            val = np.append(color[y, x].astype(np.float64), 1.0)
            for yl, wy in taps(y, hl):
                for xl, wx in taps(x, wl):
                    wi = wt * wy * wx / (s * s)
                    acc[k, yl, xl] += wi * val
                    coc_acc[k, yl, xl] += wi * abs(c)
    return acc, coc_acc


@pytest.mark.parametrize("margin", [0, 3])
@pytest.mark.parametrize("level", [1, 2, 3])
def test_level_downsample_matches_naive_splat_in_any_banding(level, margin):
    # margin: the level's cells past the right and bottom edges, filled from the frame
    # mirrored about them (the lens DOF's levels, ``coarse_margin``)
    from ssaopost._kernels import dof_lens as kd
    rng = np.random.default_rng(11 + level)
    h, w, base, nlev = 37, 53, 2.0, 5
    img = (rng.random((h, w, 3)) * 3).astype(np.float32)
    coc = rng.uniform(-40, 40, (h, w)).astype(np.float32)
    coc[5:9] = 0.3                                   # an in-focus band
    edges = _far_edges(float(coc.max()), 3)
    nk = 3 + len(edges)
    lev0 = np.empty((h, w), np.int8)
    levf = np.empty((h, w), np.float32)
    mask = np.empty((h, nlev), np.int8)
    kd.level_prep.rows(0, h, coc, base, nlev, lev0, levf, mask)
    ref, ref_coc = _naive_level_splat(img, coc, lev0, levf, edges, level, nk, margin)
    results = []
    hl = ref.shape[1]
    for cuts in ([], [1], [1, 2, 3], [hl // 2], list(range(1, hl))):
        acc = np.zeros(ref.shape, np.float32)
        coc_acc = np.zeros(ref_coc.shape, np.float32)
        span = np.full(ref.shape[:2] + (2,), -7, np.int32)
        for y0, y1 in zip([0] + cuts, cuts + [hl]):
            kd.downsample_level.rows(y0, y1, img, coc, lev0, levf, mask, edges, level, acc, coc_acc,
                                     span)
        np.testing.assert_allclose(acc, ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(coc_acc, ref_coc, rtol=1e-5, atol=1e-5)
        # the row spans hold every non-zero cell (and are tight: their end cells are non-zero)
        cols = np.arange(ref.shape[2])
        inside = (cols >= span[..., :1]) & (cols < span[..., 1:])
        assert not (ref[..., -1] > 0)[~inside].any()
        for k, yl in zip(*np.nonzero(span[..., 1] > span[..., 0])):
            assert ref[k, yl, span[k, yl, 0], -1] > 0 and ref[k, yl, span[k, yl, 1] - 1, -1] > 0
        results.append((acc, coc_acc, span))
    for acc, coc_acc, span in results[1:]:           # every banding sums in the same order
        np.testing.assert_array_equal(acc, results[0][0])
        np.testing.assert_array_equal(coc_acc, results[0][1])
        np.testing.assert_array_equal(span, results[0][2])


def test_level_mask_lists_exactly_the_levels_a_row_has_weight_on():
    # near each blend's end the float64 share rounds to a stored float32 of 1.0: the mask must
    # follow what is stored (the weights the downsample and the full-resolution pass read)
    from ssaopost._kernels import dof_lens as kd
    base, nlev = 2.5, 5
    ends = [np.float32(base * 2 ** (lev + kd.LEVEL_BLEND_OCTAVES)) for lev in range(nlev - 1)]
    ulps = np.arange(-30, 31)
    near = np.concatenate([np.float32(e) + ulps * np.spacing(e) for e in ends]).astype(np.float32)
    # one row per float32 CoC around each blend's end (these rows hold nothing else), then
    # rows of random CoCs
    rng = np.random.default_rng(21)
    coc = np.concatenate([np.repeat(near[:, None], 3, axis=1),
                          rng.uniform(-60, 60, (40, 3)).astype(np.float32)])
    h, w = coc.shape
    lev0 = np.empty((h, w), np.int8)
    levf = np.empty((h, w), np.float32)
    mask = np.empty((h, nlev), np.int8)
    kd.level_prep.rows(0, h, coc, base, nlev, lev0, levf, mask)
    share = np.zeros((h, w, nlev))
    for y in range(h):
        for x in range(w):
            if lev0[y, x] >= 0:
                share[y, x, lev0[y, x]] += 1.0 - float(levf[y, x])
                if levf[y, x] > 0:
                    share[y, x, lev0[y, x] + 1] += float(levf[y, x])
    np.testing.assert_array_equal(mask, (share > 0).any(axis=1).astype(np.int8))


def test_level_downsample_row_whose_pixels_all_carry_weight_zero():
    # float32 rounding: a CoC just under base * 2^(L + 1/2) gets levf == 1.0 (all its weight on
    # level L + 1) while level_prep's row mask still lists level L for the row; the kernel
    # scans that row and must find nothing, without reading past it (the Python version of
    # the kernel raises IndexError where the compiled one would read out of bounds)
    from ssaopost._kernels import dof_lens as kd
    h = w = 8
    base, nlev = 2.5, 4
    coc = np.full((h, w), 20.0, np.float32)
    coc[3] = np.float32(7.071067810058594)
    lev0 = np.empty((h, w), np.int8)
    levf = np.empty((h, w), np.float32)
    mask = np.empty((h, nlev), np.int8)
    kd.level_prep.rows(0, h, coc, base, nlev, lev0, levf, mask)
    # the state compiled level_prep gives row 3 (fast-math log2; exact math lands 1 ulp under)
    lev0[3], levf[3], mask[3] = 1, 1.0, (0, 1, 1, 0)
    img = texture(h, w, seed=3)
    edges = _far_edges(float(coc.max()), 3)
    nk = 3 + len(edges)
    ref, ref_coc = _naive_level_splat(img, coc, lev0, levf, edges, 1, nk)
    acc = np.zeros(ref.shape, np.float32)
    coc_acc = np.zeros(ref_coc.shape, np.float32)
    span = np.zeros(ref.shape[:2] + (2,), np.int32)
    python_kernel = getattr(kd.downsample_level.rows, "py_func", kd.downsample_level.rows)
    python_kernel(0, ref.shape[1], img, coc, lev0, levf, mask, edges, 1, acc, coc_acc, span)
    np.testing.assert_allclose(acc, ref, rtol=1e-5, atol=1e-6)


def test_non_finite_sweep():
    rng = np.random.default_rng(8)
    img = (rng.random((40, 48, 4)) * 3 - 1).astype(np.float32)      # negatives kept
    img[5, 5] = 1e5
    img[20, 30, :3] = -50.0
    img[30, 10] = np.nan
    img[31, 11] = np.inf
    depth = rng.uniform(0.3, 5, (40, 48)).astype(np.float32)
    depth[:10] = np.inf
    coc = (20.0 * (1 / 1.0 - 1 / depth)).astype(np.float32)
    coc = np.clip(coc, -30, 30)
    coc[0, 0] = np.nan
    with pytest.warns(SsaoPostWarning):
        out = apply_lens_dof(img, depth, coc, lens(lens_base_coc_px=3.0))
    assert np.isfinite(out).all()
    assert (out[..., :3] < 0).any()
    assert out[..., :3].max() <= 1e5 * 1.0001          # non-finite colour counts as 0


def test_settings_validation():
    from ssaopost.errors import SettingsError
    with pytest.raises(SettingsError):
        lens(lens_base_coc_px=0.5)
    with pytest.raises(SettingsError):
        lens(lens_far_layers=0)
