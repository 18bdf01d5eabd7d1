"""Renderer files as renderers write them: conventions, parts, views, windows, spaces."""

import json
import math

import numpy as np
import pytest
from conftest import make_camera, textured, trace_planes

from ssaopost.frames.pipeline import process_file
from ssaopost.geometry.camera import Camera
from ssaopost.geometry.spaces import (
    apply_normal_space,
    detect_depth_kind,
    detect_normal_space,
    fit_rotation,
    focal_from_positions,
)
from ssaopost.io.channels import find_roles, image_views
from ssaopost.io.exr import ExrImage, ExrPart, read_exr, write_exr
from ssaopost.io.metadata import camera_from_header, camera_from_sidecar
from ssaopost.settings import (
    AOSettings,
    CameraSettings,
    ChannelMap,
    DOFSettings,
    OutputSettings,
    Settings,
)

W, H = 64, 48


def box_scene(fov=60.0):
    """A floor and two walls (three normal directions) seen from inside a box corner."""
    cam = make_camera(W, H, fov)
    depth, normals = trace_planes(cam, [((0, -1.0, 0), (0, 1, 0)), ((1.5, 0, 0), (-1, 0, 0.3)),
                                        ((0, 0, -4.0), (0.2, 0.1, 1))])
    return cam, depth, normals


def rot(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = math.radians(deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def part(name, channels: dict, formats=None, *, window=None, display=(0, 0, W, H), attrs=()):
    names = tuple(channels)
    px = np.stack([np.asarray(channels[n], np.float32) for n in names], axis=-1)
    x, y = (window or (0, 0))[:2]
    fx, fy, fw, fh = display
    fmts = tuple((formats or {}).get(n, "float") for n in names)
    return ExrPart(name, px, names, fmts, x=x, y=y, full_x=fx, full_y=fy, full_width=fw,
                   full_height=fh, attributes=list(attrs))


def sky_to_1e10(depth):
    return np.where(np.isfinite(depth), depth, 1e10).astype(np.float32)


def _settings(**kw):
    out = kw.pop("output", {})
    return Settings(camera=CameraSettings(**kw), ao=AOSettings(method="hemisphere", radius=0.6),
                    dof=DOFSettings(method="gather", fstop=2.0, focus_distance=2.5),
                    output=OutputSettings(overwrite=True, debug_channels=True, **out))


# --------------------------------------------------------------------------- metadata

def _image(attrs):
    return ExrImage("x.exr", [part(None, {"R": np.zeros((H, W))}, attrs=attrs)])


def _exr_matrices(cam_to_world, fov_deg, aspect):
    """OpenEXR/Arnold worldToCamera and worldToNDC (row vectors, camera looking down +Z)."""
    flip = np.diag([1.0, 1.0, -1.0, 1.0])
    w2c_ours = np.linalg.inv(cam_to_world)
    w2c_exr = (flip @ w2c_ours).T                      # row-vector form
    t = math.tan(math.radians(fov_deg) / 2)
    # camera (x, y, z forward) -> NDC x = 0.5 + 0.5 x / (z t), y = 0.5 - 0.5 y aspect / (z t)
    proj = np.zeros((4, 4))
    proj[0, 0] = 0.5 / t
    proj[1, 1] = -0.5 * aspect / t
    proj[2, 0] = proj[2, 1] = 0.5
    proj[2, 3] = 1.0
    proj[3, 2] = 1.0
    return w2c_exr, w2c_exr @ proj


C2W = np.eye(4)
C2W[:3, :3] = rot((1, 0.3, 0.2), 35)
C2W[:3, 3] = (0.5, 1.2, 3.0)


def test_openexr_standard_attributes():
    w2c, w2n = _exr_matrices(C2W, 47.0, W / H)
    hdr = camera_from_header(_image([
        ("worldToCamera", "matrix", tuple(w2c.ravel())), ("worldToNDC", "matrix", tuple(w2n.ravel())),
        ("pinholeFocalLength", "float", 42.0), ("aperture", "float", 4.0), ("focus", "float", 3.5),
        ("sensorOverallDimensions", "float2", (24.0, 16.0)), ("screenWindowWidth", "float", 1.0)]))
    assert hdr["fov_deg"] == pytest.approx(47.0, abs=1e-6)
    assert hdr["focal_length_mm"] == 42.0 and hdr["sensor_width_mm"] == 24.0
    assert hdr["fstop"] == 4.0 and hdr["focus_distance"] == 3.5 and hdr["_units"]["focus_distance"] == "m"
    np.testing.assert_allclose(hdr["world_to_camera"], np.linalg.inv(C2W), atol=1e-9)
    assert hdr["_source"]["fov_deg"] == "EXR worldToNDC"
    assert hdr["_source"]["world_to_camera"] == "EXR worldToCamera"


def test_arnold_attributes_and_inches():
    w2c, w2n = _exr_matrices(C2W, 30.0, W / H)
    hdr = camera_from_header(_image([
        ("worldToCamera", "matrix", tuple(w2c.ravel())), ("worldToNDC", "matrix", tuple(w2n.ravel())),
        ("CameraFocalLength", "float", 55.0), ("CameraFilmApertureHorizontal", "float", 1.417)]))
    assert hdr["fov_deg"] == pytest.approx(30.0, abs=1e-6)
    assert hdr["_source"]["fov_deg"].startswith("Arnold worldToNDC")
    assert hdr["focal_length_mm"] == 55.0
    assert hdr["sensor_width_mm"] == pytest.approx(1.417 * 25.4)
    assert "inches" in hdr["_source"]["sensor_width_mm"]


def test_vray_attributes():
    hdr = camera_from_header(_image([
        ("cameraFov", "float", 54.4), ("cameraAperture", "float", 36.0),
        ("cameraFocalLength", "float", 35.0), ("cameraFNumber", "float", 8.0),
        ("cameraTargetDistance", "float", 1e18), ("cameraTransform", "matrix", tuple(C2W.T.ravel()))]))
    assert hdr["fov_deg"] == pytest.approx(54.4) and hdr["sensor_width_mm"] == 36.0
    assert hdr["focal_length_mm"] == 35.0 and hdr["fstop"] == 8.0
    assert "focus_distance" not in hdr          # 1e18: no target
    np.testing.assert_allclose(hdr["world_to_camera"], np.linalg.inv(C2W), atol=1e-6)
    assert hdr["_source"]["fov_deg"] == "V-Ray cameraFov"


def test_redshift_attributes():
    hdr = camera_from_header(_image([
        ("rs/camera/fov", "float", math.radians(40.0)), ("rs/camera/aperture", "float2", (36.0, 24.0)),
        ("rs/camera/FStop", "float", 2.8), ("rs/camera/DOFFocusDistance", "float", 7.5),
        ("rs/camera/transform", "matrix", tuple(C2W.ravel()))]))
    assert hdr["fov_deg"] == pytest.approx(40.0) and hdr["sensor_width_mm"] == 36.0
    assert hdr["fstop"] == pytest.approx(2.8) and hdr["focus_distance"] == 7.5
    assert "_units" in hdr and "focus_distance" not in hdr["_units"]   # scene units
    assert hdr["_source"]["focus_distance"] == "Redshift rs/camera/DOFFocusDistance"


def test_unreal_attributes_remove_overscan():
    fov_display = 50.0
    over = 0.1
    fov_data = math.degrees(2 * math.atan((1 + over) * math.tan(math.radians(fov_display) / 2)))
    hdr = camera_from_header(_image([
        ("unreal/camera/FinalImage/fov", "string", repr(fov_data)),
        ("unreal/camera/FinalImage/overscanPercent", "string", "0.1"),
        ("unreal/camera/FinalImage/fstop", "string", "2.8"),
        ("unreal/camera/FinalImage/focalDistance", "string", "350.0"),
        ("unreal/camera/FinalImage/sensorWidth", "string", "23.76"),
        ("unreal/camera/FinalImage/focalLength", "string", "35.0")]))
    assert hdr["fov_deg"] == pytest.approx(fov_display, abs=1e-4)
    assert hdr["focus_distance"] == 350.0 and hdr["fstop"] == 2.8
    assert hdr["sensor_width_mm"] == 23.76 and hdr["focal_length_mm"] == 35.0
    assert "overscan" in hdr["_source"]["fov_deg"]


def test_blender_stamp_and_precedence():
    hdr = camera_from_header(_image([("Lens", "string", "85.00 mm"), ("Camera", "string", "Cam")]))
    assert hdr["focal_length_mm"] == 85.0 and hdr["_source"]["focal_length_mm"] == "Blender stamp Lens"
    # OpenEXR's focal length beats V-Ray's and Blender's; the overridden ones are still listed
    hdr = camera_from_header(_image([("Lens", "string", "85.00 mm"), ("cameraFocalLength", "float", 50.0),
                                     ("pinholeFocalLength", "float", 24.0)]))
    assert hdr["focal_length_mm"] == 24.0
    unused = {f["source"] for f in hdr["_found"] if not f["used"]}
    assert unused == {"V-Ray cameraFocalLength", "Blender stamp Lens"}


def test_sidecar_json(tmp_path):
    p = tmp_path / "cam.json"
    p.write_text(json.dumps({"focal_length_mm": 28, "fstop": 5.6, "depth_kind": "radial",
                             "camera_to_world": C2W.tolist(), "cameraAperture": 30.0}))
    side = camera_from_sidecar(p)
    assert side["focal_length_mm"] == 28 and side["fstop"] == 5.6 and side["depth_kind"] == "radial"
    assert side["sensor_width_mm"] == 30.0
    np.testing.assert_allclose(side["world_to_camera"], np.linalg.inv(C2W))
    assert "cam.json" in side["_source"]["focal_length_mm"]


# --------------------------------------------------------------------------- spaces

def test_rotation_fit_is_robust_to_outliers():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(2000, 3))
    src /= np.linalg.norm(src, axis=1, keepdims=True)
    r_true = rot((0.2, 1, -0.4), 70)
    dst = src @ r_true.T
    dst[:400] = rng.normal(size=(400, 3))          # 20 % garbage
    dst /= np.linalg.norm(dst, axis=1, keepdims=True)
    r, res = fit_rotation(src, dst)
    assert np.degrees(np.arccos((np.trace(r.T @ r_true) - 1) / 2)) < 0.01
    assert np.median(res) < 0.05


@pytest.mark.parametrize("deg", [0.0, 40.0, 120.0])
def test_normal_space_detected_and_undone(deg):
    cam, depth, normals = box_scene()
    r_world = rot((0.3, 1.0, 0.5), deg)             # camera -> "world" rotation of the normals
    world = (normals.astype(np.float64) @ r_world.T).astype(np.float32)
    ns = detect_normal_space(world, depth, cam)
    assert ns.usable
    assert ns.space == ("camera" if deg == 0 else "world")
    back = apply_normal_space(world, ns)
    geo = np.isfinite(depth)
    np.testing.assert_allclose(back[geo], normals[geo], atol=1e-4)
    # with the matrix in the header, it is used instead of a fit
    if deg:
        w2c = np.eye(4)
        w2c[:3, :3] = r_world.T
        ns2 = detect_normal_space(world, depth, cam, world_to_camera=w2c, matrix_source="hdr")
        assert ns2.method.startswith("rotated with hdr")


def test_mirrored_normals_and_garbage():
    cam, depth, normals = box_scene()
    lefthanded = normals * np.array([1, 1, -1], np.float32)
    ns = detect_normal_space(lefthanded, depth, cam)
    assert ns.mirrored and ns.median_error_deg < 0.1
    rng = np.random.default_rng(0)
    noise = rng.normal(size=normals.shape).astype(np.float32)
    ns = detect_normal_space(noise, depth, cam)
    assert not ns.usable or ns.space == "unknown"


@pytest.mark.parametrize("kind", ["planar", "radial", "inverse"])
def test_depth_kind_detected(kind):
    cam, depth, _n = box_scene()
    i = (np.arange(W) + 0.5 - cam.cx) / cam.f_px
    j = (np.arange(H) + 0.5 - cam.cy) / cam.f_px
    ray = np.sqrt(1 + i[None, :] ** 2 + j[:, None] ** 2)
    raw = {"planar": depth, "radial": depth * ray, "inverse": np.where(np.isfinite(depth), 1 / depth, 0)}[kind]
    dk = detect_depth_kind(raw.astype(np.float32), cam)
    assert dk.kind == kind and dk.detected, dk


def test_depth_kind_from_camera_space_positions_and_fronto_parallel_guess():
    cam, depth, _n = box_scene()
    i = (np.arange(W) + 0.5 - cam.cx) / cam.f_px
    j = -(np.arange(H) + 0.5 - cam.cy) / cam.f_px
    pos = np.stack([i[None, :] * depth, j[:, None] * depth, -depth], -1)
    pos = np.where(np.isfinite(pos), pos, 0)
    dk = detect_depth_kind(np.linalg.norm(pos, axis=-1).astype(np.float32), cam, position=pos)
    assert dk.kind == "radial" and "position" in dk.method
    flat = np.full((H, W), 3.0, np.float32)          # a wall facing the camera: cannot tell
    assert not detect_depth_kind(flat, cam).detected


def test_focal_length_from_world_positions():
    cam, depth, _n = box_scene(fov=50.0)
    i = (np.arange(W) + 0.5 - cam.cx) / cam.f_px
    j = -(np.arange(H) + 0.5 - cam.cy) / cam.f_px
    pc = np.stack([i[None, :] * depth, j[:, None] * depth, -depth], -1)
    pw = pc @ C2W[:3, :3].T + C2W[:3, 3]
    wrong = Camera(W, H, cam.f_px * 1.3, cam.cx, cam.cy, 10.0, 36.0)
    f_px, spread = focal_from_positions(pw, depth, wrong)
    assert f_px == pytest.approx(cam.f_px, rel=1e-5) and spread < 1e-4


# --------------------------------------------------------------------------- files

def blender_file(path, cam, depth, normals, *, world_rot, color=None, stamp=()):
    color = textured(H, W) if color is None else color
    world = (normals.astype(np.float64) @ world_rot.T)
    i = (np.arange(W) + 0.5 - cam.cx) / cam.f_px
    j = -(np.arange(H) + 0.5 - cam.cy) / cam.f_px
    pc = np.stack([i[None, :] * depth, j[:, None] * depth, -depth], -1)
    pw = np.where(np.isfinite(pc), pc @ world_rot.T, 0.0)
    L = "ViewLayer."
    parts = [
        part(L + "Combined", {L + "Combined." + c: color[..., k] for k, c in enumerate("RGBA")},
             {L + "Combined." + c: "half" for c in "RGBA"}, attrs=[("Software", "string", "Blender"), *stamp]),
        part(L + "Depth", {L + "Depth.Z": sky_to_1e10(depth)}),
        part(L + "Position", {L + "Position." + c: pw[..., k] for k, c in enumerate("XYZ")}),
        part(L + "Normal", {L + "Normal." + c: world[..., k] for k, c in enumerate("XYZ")}),
    ]
    write_exr(path, parts, overwrite=True)
    return color


def test_blender_multilayer_matches_flat_file(tmp_path):
    from conftest import write_frame

    cam, depth, normals = box_scene(fov=60.0)
    r_world = rot((1.0, 0.2, 0.1), 75)
    color = blender_file(tmp_path / "b.exr", cam, depth, normals, world_rot=r_world)
    write_frame(tmp_path / "f.exr", color, depth, normals)
    focal = cam.focal_length_mm
    rf = process_file(tmp_path / "f.exr", tmp_path / "fo.exr", _settings(focal_length_mm=focal))
    rb = process_file(tmp_path / "b.exr", tmp_path / "bo.exr", _settings())   # no flags at all
    assert "position pass" in rb.info["camera"]["sources"]["focal_length_mm"]
    assert rb.info["camera"]["f_px"] == pytest.approx(cam.f_px, rel=1e-4)
    assert any("not camera space" in w for w in rb.warnings)
    fo = read_exr(tmp_path / "fo.exr").parts[0]
    bo = read_exr(tmp_path / "bo.exr")
    assert [p.name for p in bo.parts] == ["ViewLayer.Combined", "ViewLayer.Depth",
                                          "ViewLayer.Position", "ViewLayer.Normal"]
    np.testing.assert_allclose(bo.parts[0].channel("AO.Y"), fo.channel("AO.Y"), atol=2e-3)
    np.testing.assert_allclose(bo.parts[0].channel("ViewLayer.Combined.R"), fo.channel("R"), atol=4e-3)
    src = read_exr(tmp_path / "b.exr")
    for k in (1, 2, 3):   # data parts untouched
        np.testing.assert_array_equal(bo.parts[k].pixels, src.parts[k].pixels)


def stereo_multipart(path, *, crop_depth=True):
    """Two views as parts (``view`` attribute), a depth part per view with a smaller data
    window, no normals, a shared uint-free extra part."""
    cam, depth, _n = box_scene()
    parts = []
    for v, shift in (("left", 0.0), ("right", 0.3)):
        color = textured(H, W, seed=1 if v == "left" else 2)
        parts.append(part(f"{v}.rgba", {"R": color[..., 0], "G": color[..., 1], "B": color[..., 2],
                                        "A": color[..., 3]}, {c: "half" for c in "RGBA"},
                          attrs=[("view", "string", v), ("multiView", "string[2]", ("left", "right")),
                                 ("pinholeFocalLength", "float", float(cam.focal_length_mm))]))
        d = sky_to_1e10(depth + shift)
        if crop_depth:
            parts.append(part(f"{v}.depth", {"Z": d[4:40, 2:60]}, window=(2, 4),
                              attrs=[("view", "string", v)]))
        else:
            parts.append(part(f"{v}.depth", {"Z": d}, attrs=[("view", "string", v)]))
    parts.append(part("notes", {"mask.Y": np.ones((H, W))}))
    write_exr(path, parts, overwrite=True)
    return cam


def test_multipart_multiview_keeps_every_part_and_channel(tmp_path):
    cam = stereo_multipart(tmp_path / "s.exr")
    src = read_exr(tmp_path / "s.exr")
    views = image_views(src)
    assert views.names == ("left", "right") and views.default == "left"
    roles = find_roles(src, ChannelMap())
    assert roles.color_part == 0 and roles.depth.part == 1 and roles.normals is None
    r = process_file(tmp_path / "s.exr", tmp_path / "o.exr", _settings())
    assert any("reconstructing normals" in w for w in r.warnings)
    out = read_exr(tmp_path / "o.exr")
    assert [p.name for p in out.parts] == [p.name for p in src.parts]
    for po, ps in zip(out.parts, src.parts):
        assert set(ps.channel_names) <= set(po.channel_names)
        assert (po.x, po.y, po.width, po.height) == (ps.x, ps.y, ps.width, ps.height)
        assert po.attribute("view") == ps.attribute("view")
    assert not np.array_equal(out.parts[0].channel("R"), src.parts[0].channel("R"))
    for k in (1, 2, 3, 4):
        np.testing.assert_array_equal(out.parts[k].pixels, src.parts[k].pixels)
    # outside the depth part's (cropped) data window the depth is unknown: sky, AO 1
    assert np.all(out.parts[0].channel("AO.Y")[:4] == 1.0)
    # --view right: the right view's colour part gets the composite
    process_file(tmp_path / "s.exr", tmp_path / "r.exr", Settings(
        ao=AOSettings(method="hemisphere", radius=0.6), dof=None,
        channels=ChannelMap(view="right"), output=OutputSettings(overwrite=True)))
    out = read_exr(tmp_path / "r.exr")
    np.testing.assert_array_equal(out.parts[0].pixels, src.parts[0].pixels)
    assert not np.array_equal(out.parts[2].channel("R"), src.parts[2].channel("R"))


def test_single_part_multiview_naming_and_unknown_view(tmp_path):
    cam, depth, normals = box_scene()
    c = textured(H, W)
    ch = {"R": c[..., 0], "G": c[..., 1], "B": c[..., 2], "Z": sky_to_1e10(depth),
          "right.R": c[..., 1], "right.G": c[..., 2], "right.B": c[..., 0], "right.Z": sky_to_1e10(depth)}
    write_exr(tmp_path / "mv.exr", [part(None, ch, attrs=[("multiView", "string[2]", ("left", "right"))])],
              overwrite=True)
    img = read_exr(tmp_path / "mv.exr")
    assert find_roles(img, ChannelMap()).color[0].name == "R"
    roles = find_roles(img, ChannelMap(view="right"))
    assert [r.name for r in roles.color] == ["right.R", "right.G", "right.B"] and roles.depth.name == "right.Z"
    from ssaopost.errors import ChannelNotFoundError

    with pytest.raises(ChannelNotFoundError, match="no view 'centre'; views: left, right"):
        find_roles(img, ChannelMap(view="centre"))


@pytest.mark.parametrize("window", [(-8, -8, W + 16, H + 16), (8, 4, W - 16, H - 12)])
def test_overscan_and_crop_windows(tmp_path, window):
    """The data window larger (overscan) or smaller (crop) than the display window: the camera
    centre follows the display window, windows survive, and the overlap agrees with the plain
    render of the same scene."""
    x, y, w, h = window
    big = make_camera(W + 32, H + 24, 60.0)
    full_cam = Camera(W + 32, H + 24, big.f_px, big.cx, big.cy, big.focal_length_mm, 36.0)
    depth_all, normals_all = trace_planes(full_cam, [((0, -1.0, 0), (0, 1, 0)),
                                                     ((1.5, 0, 0), (-1, 0, 0.3)),
                                                     ((0, 0, -4.0), (0.2, 0.1, 1))])
    color_all = textured(H + 24, W + 32)
    ox, oy = 16, 12          # display window origin inside the big render
    sl = np.s_[oy + y:oy + y + h, ox + x:ox + x + w]

    def frame(sl, win):
        ch = {"R": color_all[sl][..., 0], "G": color_all[sl][..., 1], "B": color_all[sl][..., 2],
              "Z": sky_to_1e10(depth_all[sl]), "N.X": normals_all[sl][..., 0],
              "N.Y": normals_all[sl][..., 1], "N.Z": normals_all[sl][..., 2]}
        return part(None, ch, window=win, display=(0, 0, W, H))

    write_exr(tmp_path / "w.exr", [frame(sl, (x, y))], overwrite=True)
    write_exr(tmp_path / "d.exr", [frame(np.s_[oy:oy + H, ox:ox + W], (0, 0))], overwrite=True)
    focal = full_cam.f_px * 36.0 / W     # focal length on the display window's width
    s = Settings(camera=CameraSettings(focal_length_mm=focal), ao=AOSettings(method="hemisphere", radius=0.6),
                 dof=None, output=OutputSettings(overwrite=True, debug_channels=True))
    rw = process_file(tmp_path / "w.exr", tmp_path / "wo.exr", s)
    process_file(tmp_path / "d.exr", tmp_path / "do.exr", s)
    assert rw.info["camera"]["f_px"] == pytest.approx(full_cam.f_px)
    wo = read_exr(tmp_path / "wo.exr").parts[0]
    do = read_exr(tmp_path / "do.exr").parts[0]
    assert (wo.x, wo.y, wo.width, wo.height) == (x, y, w, h)
    assert (wo.full_x, wo.full_y, wo.full_width, wo.full_height) == (0, 0, W, H)
    if w > W:
        # overscan: the guard band is used, so the display window matches a plain render of
        # the whole (bigger) array with the same pinhole, everywhere
        plain = frame(sl, (0, 0))
        plain.full_width, plain.full_height = w, h
        write_exr(tmp_path / "p.exr", [plain], overwrite=True)
        s2 = Settings(camera=CameraSettings(focal_length_mm=full_cam.f_px * 36.0 / w),
                      ao=s.ao, dof=None, output=s.output)
        process_file(tmp_path / "p.exr", tmp_path / "po.exr", s2)
        po = read_exr(tmp_path / "po.exr").parts[0]
        np.testing.assert_allclose(wo.channel("AO.Y"), po.channel("AO.Y"), atol=1e-6)
        assert rw.info["camera"]["f_px"] == pytest.approx(full_cam.f_px)
    else:
        # crop: inside the crop, away from its border (kernel reach), as the full render
        x0, y0, x1, y1 = x + 6, y + 6, x + w - 6, y + h - 6
        a = wo.channel("AO.Y")[y0 - y:y1 - y, x0 - x:x1 - x]
        b = do.channel("AO.Y")[y0:y1, x0:x1]
        np.testing.assert_allclose(a, b, atol=1e-5)


def test_flatten_writes_one_part(tmp_path):
    stereo_multipart(tmp_path / "s.exr", crop_depth=True)
    process_file(tmp_path / "s.exr", tmp_path / "o.exr", _settings(output={"flatten": True}))
    out = read_exr(tmp_path / "o.exr")
    assert len(out.parts) == 1
    names = out.parts[0].channel_names
    assert names[:4] == ("R", "G", "B", "A") and "Z" in names and "mask.Y" in names
    assert out.parts[0].attribute("view") is None


def test_sidecar_camera_is_used(tmp_path):
    cam, depth, normals = box_scene()
    from conftest import write_frame

    write_frame(tmp_path / "f.exr", textured(H, W), depth, normals)
    side = tmp_path / "cam.json"
    side.write_text(json.dumps({"fov_deg": 60.0, "fstop": 3.3, "focus_distance": 2.2}))
    s = Settings(camera=CameraSettings(camera_file=str(side)), ao=None,
                 dof=DOFSettings(method="gather"), output=OutputSettings(overwrite=True))
    r = process_file(tmp_path / "f.exr", tmp_path / "o.exr", s)
    assert r.info["camera"]["f_px"] == pytest.approx(cam.f_px)
    assert r.info["fstop"] == 3.3 and r.info["focus_distance"] == pytest.approx(2.2)
