import math

import numpy as np
import pytest
from conftest import make_camera
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from ssaopost.dof.optics import LensConstants, autofocus_distance, check_focus, coc_px
from ssaopost.errors import SettingsError
from ssaopost.geometry.camera import Camera, linearize_depth, resolve_camera, sky_mask
from ssaopost.settings import CameraSettings, DOFSettings


def test_resolve_camera_defaults_and_fov():
    cam = resolve_camera(CameraSettings(), 640, 360)
    assert cam.f_px == pytest.approx(50 / 36 * 640)
    assert cam.sources["focal_length_mm"] == "default"
    cam = resolve_camera(CameraSettings(fov_deg=90.0), 640, 360)
    assert cam.f_px == pytest.approx(320.0)
    assert cam.fov_deg == pytest.approx(90.0)
    # header values are used unless a flag overrides them
    cam = resolve_camera(CameraSettings(), 640, 360, header={"focal_length_mm": 35.0})
    assert cam.focal_length_mm == 35.0 and cam.sources["focal_length_mm"] == "header"
    cam = resolve_camera(CameraSettings(focal_length_mm=85.0), 640, 360, header={"focal_length_mm": 35.0})
    assert cam.focal_length_mm == 85.0


def test_overscan_principal_point():
    # data window 10 px larger on each side than a 100x50 display window
    cam = resolve_camera(CameraSettings(fov_deg=90.0), 120, 70, display_width=100,
                         display_height=50, offset_x=-10, offset_y=-10)
    assert cam.f_px == pytest.approx(50.0)
    assert (cam.cx, cam.cy) == (60.0, 35.0)


@hsettings(max_examples=200, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(1e-3, 1e5),
       st.floats(10.0, 170.0))
def test_projection_round_trip(i, j, depth, fov):
    cam = resolve_camera(CameraSettings(fov_deg=fov), 64, 48)
    x, y, z = cam.pixel_to_view(i, j, depth)
    i2, j2, d2 = cam.view_to_pixel(x, y, z)
    assert i2 == pytest.approx(i, abs=1e-6 * max(1.0, abs(i)))
    assert j2 == pytest.approx(j, abs=1e-6 * max(1.0, abs(j)))
    assert d2 == pytest.approx(depth, rel=1e-12)


def test_sky_mask_and_linearize():
    raw = np.array([[np.inf, np.nan, 0.0, -1.0, 1e10, 2.0]], np.float32)
    assert sky_mask(raw).tolist() == [[True, True, True, True, True, False]]
    cam = make_camera(6, 1)
    out = linearize_depth(raw, "planar", cam)
    assert np.isinf(out[0, :5]).all() and out[0, 5] == 2.0


def test_linearize_radial_and_ndc():
    cam = make_camera(16, 8)
    planar = np.full((8, 16), 3.0, np.float32)
    i = (np.arange(16) + 0.5 - cam.cx) / cam.f_px
    j = (np.arange(8) + 0.5 - cam.cy) / cam.f_px
    radial = planar * np.sqrt(1 + i[None, :] ** 2 + j[:, None] ** 2)
    np.testing.assert_allclose(linearize_depth(radial, "radial", cam), planar, rtol=1e-6)
    n, f = 0.1, 100.0
    z = np.array([[0.1, 1.0, 10.0, 99.0]])
    ndc = ((f + n) / (f - n) - 2 * f * n / ((f - n) * z) + 1) / 2
    np.testing.assert_allclose(linearize_depth(ndc, "ndc", cam, n, f), z, rtol=1e-4)
    assert np.isinf(linearize_depth(np.array([[1.0]]), "ndc", cam, n, f)).all()


def _lens(S=2.0, A=0.05, f_px=500.0, max_coc=1e9):
    return LensConstants(A, f_px, S, max_coc)


def test_coc_zero_at_focus_signed_and_monotonic():
    lens = _lens()
    z = np.linspace(0.2, 50, 500)
    c = coc_px(z, lens)
    assert coc_px(np.array([2.0]), lens)[0] == pytest.approx(0.0, abs=1e-5)
    assert (c[z < 2.0] < 0).all() and (c[z > 2.0] > 0).all()
    assert np.all(np.diff(c) > 0)  # grows monotonically away from focus on both sides
    # sky: the far limit A f_px / S
    assert coc_px(np.array([np.inf]), lens)[0] == pytest.approx(0.05 * 500 / 2.0, rel=1e-6)


@hsettings(max_examples=200, deadline=None)
@given(st.floats(0.01, 1e4), st.floats(0.06, 1e4), st.floats(1e-4, 1.0), st.floats(10, 5000))
def test_coc_formula_properties(z, s, aperture, f_px):
    lens = _lens(S=s, A=aperture, f_px=f_px, max_coc=1e12)
    c = float(coc_px(np.array([z]), lens)[0])
    expected = aperture * f_px * (1 / s - 1 / z)
    assert math.isfinite(c)
    assert c == pytest.approx(expected, rel=1e-5, abs=1e-5)
    assert abs(c) <= aperture * f_px * max(1 / s, 1 / z) * (1 + 1e-6)


def test_coc_clamped_and_finite():
    lens = _lens(max_coc=20.0)
    c = coc_px(np.array([1e-6, 0.0, -1.0, np.nan, np.inf]), lens)
    assert np.isfinite(c).all() and np.abs(c).max() <= 20.0


def test_autofocus_ignores_sky_and_focus_checks():
    d = np.full((9, 9), 3.0, np.float32)
    d[4, 4] = np.inf
    assert autofocus_distance(d) == 3.0
    assert math.isinf(autofocus_distance(np.full((5, 5), np.inf)))
    with pytest.raises(SettingsError):
        autofocus_distance(d, (20, 1))
    cam = make_camera()
    dof = DOFSettings()
    with pytest.raises(SettingsError, match="focal length"):
        check_focus(0.01, cam, dof, from_user=True)
    with pytest.warns(UserWarning, match="autofocus"):
        v = check_focus(0.01, cam, dof, from_user=False)
    assert v > cam.focal_length_mm * 1e-3
