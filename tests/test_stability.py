"""Numerical stability end to end: no NaN or Inf in any output, ever, on hard inputs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_camera, textured, trace_planes, write_frame

from ssaopost._kernels._jit import threads
from ssaopost.frames.pipeline import process_file
from ssaopost.io.exr import read_exr
from ssaopost.settings import AOSettings, CameraSettings, DOFSettings, OutputSettings, Settings

AO_METHODS = ["hemisphere", "gtao"]
DOF_METHODS = ["gather", "lens"]


def _settings(ao_method="hemisphere", dof_method="gather", **dof):
    dof_kw = dict(method=dof_method, fstop=2.0, focus_distance=2.5)
    dof_kw.update(dof)
    return Settings(camera=CameraSettings(fov_deg=60.0, focal_length_mm=None),
                    ao=AOSettings(method=ao_method, radius=0.5),
                    dof=DOFSettings(**dof_kw), output=OutputSettings(debug_channels=True))


def _run(tmp_path, color, depth, normals, settings, name="f"):
    src = write_frame(tmp_path / f"{name}.exr", color, depth, normals)
    r = process_file(src, tmp_path / f"{name}_out.exr", settings)
    part = read_exr(tmp_path / f"{name}_out.exr").parts[0]
    for ch in ("R", "G", "B", "A", "AO.Y", "CoC.Y"):
        if ch in part.channel_names or ch in "RGBA":
            assert np.isfinite(part.channel(ch)).all(), ch
    return r, part


@pytest.mark.parametrize("ao_method", AO_METHODS)
@pytest.mark.parametrize("dof_method", DOF_METHODS)
@pytest.mark.parametrize("sentinel", [np.inf, np.nan, 0.0, -5.0, 1e10, np.float32(3.4e38)])
def test_depth_sentinels(tmp_path, ao_method, dof_method, sentinel):
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    depth[:, :6] = sentinel
    depth[::5, ::7] = sentinel
    _r, part = _run(tmp_path, textured(24, 40), depth, normals, _settings(ao_method, dof_method))
    sky = part.channel("AO.Y")[:, :6]
    assert (sky == 1.0).all()


@pytest.mark.parametrize("ao_method", AO_METHODS)
@pytest.mark.parametrize("dof_method", DOF_METHODS)
def test_depth_range_1e_minus4_to_1e6(tmp_path, ao_method, dof_method):
    cam = make_camera(48, 32)
    depth = np.geomspace(1e-4, 1e6, 48 * 32).reshape(32, 48).astype(np.float32)
    normals = np.zeros((32, 48, 3), np.float32)
    normals[..., 2] = 1
    _run(tmp_path, textured(32, 48), depth, normals, _settings(ao_method, dof_method))


@pytest.mark.parametrize("dof_method", DOF_METHODS)
@pytest.mark.parametrize("dof_kw", [
    dict(fstop=0.5), dict(fstop=64.0), dict(focus_distance=float("inf")),
    dict(focus_distance=0.0315),        # just beyond the 31.2 mm focal length of a 60 deg fov on 36 mm
])
def test_coc_singularities(tmp_path, dof_method, dof_kw):
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    depth[10:14, 10:14] = 0.001       # surfaces nearer than the focal length
    r, part = _run(tmp_path, textured(24, 40), depth, normals, _settings(dof_method=dof_method, **dof_kw))
    assert np.abs(part.channel("CoC.Y")).max() <= 20.0 + 1e-4


def test_autofocus_closer_than_focal_length_is_clamped_and_written(tmp_path):
    cam = make_camera(40, 24)
    depth = np.full((24, 40), 3.0, np.float32)
    depth[8:16, 15:25] = 0.001        # the centre pixel is inside the lens
    normals = np.zeros((24, 40, 3), np.float32)
    normals[..., 2] = 1
    s = Settings(camera=CameraSettings(fov_deg=60.0), ao=None,
                 dof=DOFSettings(method="gather", fstop=2.0), output=OutputSettings(debug_channels=True))
    r, _part = _run(tmp_path, textured(24, 40), depth, normals, s)
    assert any("autofocus" in w and "focal length" in w for w in r.warnings)
    assert r.info["focus_distance"] > 0.0311


@pytest.mark.parametrize("ao_method", AO_METHODS)
@pytest.mark.parametrize("dof_method", DOF_METHODS)
@pytest.mark.parametrize("shape", [(1, 1), (1, 17), (17, 1), (3, 3), (2, 200), (200, 2)])
def test_tiny_and_extreme_images(tmp_path, ao_method, dof_method, shape):
    h, w = shape
    cam = make_camera(w, h, 60.0)
    depth, normals = trace_planes(cam, [((0, -0.5, 0), (0, 1, 0)), ((0, 0, -3.0), (0, 0, 1))])
    _run(tmp_path, textured(h, w), depth, normals, _settings(ao_method, dof_method))


@pytest.mark.parametrize("dof_method", DOF_METHODS)
def test_hdr_and_negative_colour_kept(tmp_path, dof_method):
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    color = textured(24, 40)
    color[::2, ::2, :3] = 1e5 / 2          # half-float range: HDR highlights next to...
    color[1::2, 1::2, :3] = 1e-3           # ...deep shadows
    color[:, -6:, :3] = -0.25              # renderer filter ringing
    s = _settings(dof_method=dof_method, focus_distance=3.0)
    _r, part = _run(tmp_path, color, depth, normals, s)
    assert part.channel("R")[:, -3:].max() < 0     # negatives survive, not clipped or NaN


def test_nan_colour_is_repaired_with_warning(tmp_path):
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    color = textured(24, 40)
    color[5, 5, 0] = np.nan
    color[6, 6, 1] = np.inf
    r, _ = _run(tmp_path, color, depth, normals, _settings())
    assert any("NaN or infinite colour" in w for w in r.warnings)


@pytest.mark.parametrize("ao_method", AO_METHODS)
@pytest.mark.parametrize("dof_method", DOF_METHODS)
def test_deterministic_across_threads_and_runs(tmp_path, ao_method, dof_method):
    cam = make_camera(48, 32)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    src = write_frame(tmp_path / "f.exr", textured(32, 48), depth, normals)
    outs = []
    for k, n in enumerate((1, 2, 2)):
        with threads(n):
            process_file(src, tmp_path / f"o{k}.exr", _settings(ao_method, dof_method))
        outs.append(read_exr(tmp_path / f"o{k}.exr").parts[0].pixels)
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[1], outs[2])
