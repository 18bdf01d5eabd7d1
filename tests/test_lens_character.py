"""Lens character (issue 25): the anamorphic aperture ratio, checked analytically (bokeh extent,
orientation and second moments of an isolated highlight, energy, ratio 1 = round), on hard
inputs, through the settings and the command line."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from ssaopost_cli.main import cli

from ssaopost.dof.lens import aperture_tables, apply_lens_dof, span_tables
from ssaopost.errors import SettingsError
from ssaopost.io.exr import read_exr
from ssaopost.measure import lens_bench
from ssaopost.settings import DOFSettings


def _point_bokeh(settings, coc=20.0, size=65, sign=1.0):
    """One bright pixel on a black background behind the focus (CoC ``coc``); a near
    highlight (sign -1) sits on the same far background."""
    color = np.zeros((size, size, 3), np.float32)
    c = size // 2
    color[c, c] = 100.0
    cocs = np.full((size, size), coc, np.float32)
    cocs[c, c] = sign * coc
    out = apply_lens_dof(color, np.ones((size, size), np.float32), cocs, settings)
    return out[..., 0].astype(np.float64), c


def _moments(img, c):
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    s = img.sum()
    my, mx = (img * yy).sum() / s, (img * xx).sum() / s
    return (my - c, mx - c, (img * (yy - my) ** 2).sum() / s, (img * (xx - mx) ** 2).sum() / s,
            (img * (yy - my) * (xx - mx)).sum() / s)


@pytest.mark.parametrize("ratio", [2.0, 0.5, 1.5])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ratio_scales_the_bokeh_width_by_one_over_ratio(ratio, sign):
    # Cycles divides the aperture point's x by the ratio: the bokeh keeps its height (the CoC)
    # and is 1/ratio as wide; a disc of diameter c has variance c^2 / 16 per axis (plus the
    # spans' 1 px box, 1/12, in x)
    s = DOFSettings(method="lens", lens_base_coc_px=64.0, aperture_ratio=ratio)
    img, c = _point_bokeh(s, coc=20.0, sign=sign)
    dy, dx, vy, vx, cxy = _moments(img, c)
    assert abs(dy) < 0.05 and abs(dx) < 0.05 and abs(cxy) < 0.05
    assert vy == pytest.approx(20.0 ** 2 / 16, rel=0.03)
    assert vx == pytest.approx(20.0 ** 2 / 16 / ratio ** 2 + 1 / 12, rel=0.05)
    # pixels touched: the extent plus up to two partly covered pixels at the ends
    rows = np.flatnonzero(img.sum(axis=1) > 1e-6)
    cols = np.flatnonzero(img.sum(axis=0) > 1e-6)
    assert 20 <= rows.size <= 20 + 2
    assert 20 / ratio <= cols.size <= 20 / ratio + 2


def test_ratio_with_blades_squeezes_the_polygon():
    s = DOFSettings(method="lens", lens_base_coc_px=64.0, blades=6, blade_rotation_deg=15.0,
                    aperture_ratio=2.0)
    img, c = _point_bokeh(s)
    rnd = DOFSettings(method="lens", lens_base_coc_px=64.0, blades=6, blade_rotation_deg=15.0)
    ref, _ = _point_bokeh(rnd)
    _dy, _dx, vy, vx, _ = _moments(img, c)
    _dy, _dx, vy0, vx0, _ = _moments(ref, c)
    assert vy == pytest.approx(vy0, rel=0.02)
    assert vx - 1 / 12 == pytest.approx((vx0 - 1 / 12) / 4, rel=0.05)


def test_ratio_one_is_the_round_aperture_bit_for_bit():
    for blades, rot in ((0, 0.0), (6, 15.0)):
        a = span_tables(blades, rot, 8.0)
        b = span_tables(blades, rot, 8.0, 1.0)
        for x, y in zip(a[2:], b[2:]):
            np.testing.assert_array_equal(x, y)
    rng = np.random.default_rng(3)
    color = rng.random((40, 56, 3), dtype=np.float32)
    coc = (rng.random((40, 56), dtype=np.float32) - 0.4) * 30
    depth = np.ones((40, 56), np.float32)
    np.testing.assert_array_equal(
        apply_lens_dof(color, depth, coc, DOFSettings(aperture_ratio=1.0)),
        apply_lens_dof(color, depth, coc, DOFSettings()))


def test_ratio_table_area_is_the_ellipse():
    _tabs, area = aperture_tables(0, 0.0, 2.0)
    assert area == pytest.approx(np.pi / 2, rel=1e-4)


@pytest.mark.parametrize("coc", [16.0, 24.0])
def test_energy_of_isolated_highlights(coc, monkeypatch):
    # every source is normalised by its own shape's area, and a highlight's coverage stays on
    # its coarse levels (its colour alone goes to level 0): exact for every position-independent
    # aperture, with the levels or at full resolution. The cat's eye's far highlights carry the
    # light of the vignetted thin lens whose pixels average their passing rays (2-6 % less
    # here, the slow reference below; its near ones keep theirs): the frame's total follows
    # that within 1 % (see test_cats_eye_far_highlight_keeps_the_vignetted_thin_lens_light).
    monkeypatch.setattr(lens_bench, "ENERGY_COC_PX", coc)
    monkeypatch.setattr(lens_bench, "ENERGY_FULL_BASE", coc)
    color, depth, cocs = lens_bench.highlight_frame(coc=coc)
    h, w = cocs.shape
    centres = [(y, x) for y, x in zip(*np.nonzero(color[..., 0] > 0))
               if color[y - 1, x, 0] > 0 and color[y + 1, x, 0] > 0 and color[y, x - 1, 0] > 0
               and color[y, x + 1, 0] > 0]
    rows = lens_bench.energy_rows()
    for row in rows:
        amount = {"cat's eye 0.5": 0.5, "cat's eye 1": 1.0}.get(row["aperture"])
        if amount is None:
            assert row["energy_full"] == pytest.approx(1.0, abs=0.001), row
            assert row["energy_levels"] == pytest.approx(1.0, abs=0.005), row
            continue
        r_corner = float(np.hypot(w / 2, h / 2))
        expect = np.mean([lens_bench.vignetted_thin_lens_energy(
            x + 0.5 - w / 2, y + 0.5 - h / 2, coc / 2, amount, r_corner, step=0.1)
            if cocs[y, x] > 0 else 1.0 for y, x in centres])
        assert row["energy_full"] == pytest.approx(expect, abs=0.01), row
        assert row["energy_levels"] == pytest.approx(expect, abs=0.01), row


def _highlight_grid(coc, offset, nx=3, ny=2):
    """3x3 px highlights 3 CoCs apart (their bokeh never touch, also 2 CoCs wide at ratio
    0.5), alternately behind the focus on a black background of CoC +coc and in front of it
    (-coc): (colour, depth, CoC, centres). The frame's sides are multiples of 16 px: a
    highlight within a CoC of the right or bottom edge of a frame whose side is not a multiple
    of the coarsest level's pixel gains light (the coarse layers lose coverage past the edge:
    docs/lens-character.md, Limits)."""
    step = int(3 * coc)
    h, w = -(-ny * step // 16) * 16, -(-nx * step // 16) * 16
    color = np.zeros((h, w, 3), np.float32)
    cocs = np.full((h, w), coc, np.float32)
    centres = []
    for j in range(ny):
        for i in range(nx):
            y, x = step // 2 + j * step + offset[0], step // 2 + i * step + offset[1]
            color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
            cocs[y - 1:y + 2, x - 1:x + 2] = coc if (i + j) % 2 == 0 else -coc
            centres.append((y, x))
    return color, np.ones((h, w), np.float32), cocs, centres


@pytest.mark.parametrize("coc", [13.0, 24.0, 48.0])
def test_each_highlight_keeps_its_light_through_every_aperture_with_the_levels(coc, tmp_path):
    # the bound, 0.5 %, per highlight (behind and in front of the focus, at two
    # positions against the levels' pixels) with the default levels: each of these CoCs has a
    # coarse level, where the highlights' exact shape at level 0 used to leave a hole of the
    # coarse approximation's shape in the layer's coverage (ratio 2 lost 1.2-1.5 %, the star
    # with ratio 2 up to 4 %)
    apertures = [{}, {"aperture_ratio": 2.0}, {"aperture_ratio": 0.5},
                 {"blades": 6, "blade_rotation_deg": 15.0, "aperture_ratio": 2.0},
                 {"blades": 5, "aperture_ratio": 0.5}, {"aperture_image": "star"},
                 {"aperture_image": "star", "aperture_ratio": 2.0}]
    r = int(1.5 * coc)
    for offset in ((0, 0), (1, 3)):
        color, depth, cocs, centres = _highlight_grid(coc, offset)
        src = color.astype(np.float64).sum(axis=2)
        for fields in apertures:
            out = apply_lens_dof(color, depth, cocs, DOFSettings(
                **lens_bench._with_files(fields, tmp_path))).astype(np.float64).sum(axis=2)
            for y, x in centres:
                win = (slice(max(y - r, 0), y + r + 1), slice(max(x - r, 0), x + r + 1))
                assert out[win].sum() / src[win].sum() == pytest.approx(1.0, abs=0.005), \
                    (fields, offset, (y, x))


@pytest.mark.parametrize("base", [16.0, 6.0])
def test_cats_eye_far_highlight_keeps_the_vignetted_thin_lens_light(base):
    # What keeps the light means for the cat's eye: the barrel clips the aperture, and a pixel
    # of the vignetted thin lens (the ray caster's truth) averages the rays that pass, so a
    # uniform surface stays uniform and a lamp's bokeh carries the light that its pixels'
    # passing rays see: 4 % less than the round lens's here. The lens DOF's far field is
    # normalised by the layer's coverage, which does the same. A far highlight swept across
    # the position bins' edges (x 71, y 72) follows that light within the issue's 0.5 % at full
    # resolution and 2 % with the levels (hard bin edges: -7.7 % at full resolution, a seam in
    # the coverage; the bins are now dithered). The near field keeps its light exactly: next test.
    w, h, coc, amount = 320, 180, 16.0, 1.0
    r_corner = float(np.hypot(w / 2, h / 2))
    y = 70
    for x in range(40, 100, 6):
        color = np.zeros((h, w, 3), np.float32)
        color[y - 1:y + 2, x - 1:x + 2] = 50.0
        out = apply_lens_dof(color, np.ones((h, w), np.float32), np.full((h, w), coc, np.float32),
                             DOFSettings(cats_eye=amount, lens_base_coc_px=base))
        ref = lens_bench.vignetted_thin_lens_energy(x + 0.5 - w / 2, y + 0.5 - h / 2, coc / 2,
                                                    amount, r_corner)
        assert out.astype(np.float64).sum() / color.sum() == pytest.approx(
            ref, abs=0.005 if base >= coc else 0.02), x


def test_cats_eye_keeps_the_near_field_light():
    color, depth, coc = lens_bench.highlight_frame()
    color[(coc > 0) & (color.max(axis=-1) > 0)] = 0.0       # the near highlights only
    for base in (6.0, 64.0):
        out = apply_lens_dof(color, depth, coc, DOFSettings(lens_base_coc_px=base, cats_eye=1.0))
        assert out.sum() / color.sum() == pytest.approx(1.0, abs=1e-3)


def test_ratio_non_finite_inputs_give_finite_output():
    color = np.ones((24, 30, 3), np.float32)
    color[3, 4] = np.nan
    color[10, 10] = np.inf
    coc = np.full((24, 30), 9.0, np.float32)
    coc[5, 5] = np.inf
    coc[6, 6] = np.nan
    coc[7, 7] = -np.inf
    with pytest.warns(Warning):
        out = apply_lens_dof(color, np.ones((24, 30), np.float32), coc,
                             DOFSettings(aperture_ratio=0.5, max_coc_px=12.0))
    assert np.isfinite(out).all()


@pytest.mark.parametrize("bad", [0.0, 0.05, 11.0, float("nan"), float("inf"), "2"])
def test_ratio_validated(bad):
    with pytest.raises(SettingsError, match="--aperture-ratio"):
        DOFSettings(aperture_ratio=bad)


def test_cli_apply_and_preset_record_the_ratio(tmp_path, frame_file):
    runner = CliRunner()
    out = tmp_path / "o.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out), "--fov", "60", "--no-ao",
                            "--fstop", "1.4", "--focus-distance", "3", "--aperture-ratio", "2"])
    assert r.exit_code == 0, r.output
    rec = json.loads(read_exr(out).parts[0].attribute("ssaopost:settings"))
    assert rec["dof"]["aperture_ratio"] == 2.0
    r = runner.invoke(cli, ["info", str(out)])
    assert r.exit_code == 0 and "aperture_ratio" in r.output
    preset = tmp_path / "look.toml"
    preset.write_text("aperture-ratio = 0.5\n")
    out2 = tmp_path / "p.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out2), "--fov", "60", "--no-ao",
                            "--config", str(preset)])
    assert r.exit_code == 0, r.output
    assert json.loads(read_exr(out2).parts[0].attribute("ssaopost:settings"))["dof"][
        "aperture_ratio"] == 0.5
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "x.exr"),
                            "--aperture-ratio", "0"])
    assert r.exit_code == 2 and "--aperture-ratio" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.exr").exists()


# --------------------------------------------------------------------------- aperture image

def _write_aperture(path, mask):
    from ssaopost.io.exr import write_channels

    write_channels(path, {"Y": np.asarray(mask, np.float32)})
    return str(path)


def test_aperture_image_shape_orientation_and_energy(tmp_path):
    # an L-shaped picture: the far bokeh shows it upright (row 0 at the top), the near one
    # rotated 180 degrees; the light of the highlight is kept
    m = np.zeros((32, 32), np.float32)
    m[:, :8] = 1.0            # left bar
    m[24:, :] = 1.0           # bottom bar
    path = _write_aperture(tmp_path / "l.exr", m)
    s = DOFSettings(method="lens", lens_base_coc_px=64.0, aperture_image=path)
    for sign in (1.0, -1.0):
        img, c = _point_bokeh(s, coc=32.0, sign=sign)
        assert img.sum() == pytest.approx(100.0, rel=1e-4)
        # quadrants relative to the highlight: the L's corner is bottom-left when upright
        bl = img[c + 4:, :c - 4].sum()
        tr = img[:c - 4, c + 4:].sum()
        if sign > 0:
            assert bl > 0.2 * img.sum() and tr < 1e-6 * img.sum()
        else:
            assert tr > 0.2 * img.sum() and bl < 1e-6 * img.sum()


def test_aperture_image_of_a_disc_matches_the_round_aperture(tmp_path):
    n = 128
    c = (np.arange(n) + 0.5) / n * 2 - 1
    disc = (np.hypot(*np.meshgrid(c, c)) <= 1.0).astype(np.float32)
    path = _write_aperture(tmp_path / "disc.exr", disc)
    a, cc = _point_bokeh(DOFSettings(lens_base_coc_px=64.0, aperture_image=path), coc=24.0)
    b, _ = _point_bokeh(DOFSettings(lens_base_coc_px=64.0), coc=24.0)
    ma, mb = _moments(a, cc), _moments(b, cc)
    assert ma[2] == pytest.approx(mb[2], rel=0.03) and ma[3] == pytest.approx(mb[3], rel=0.03)
    assert np.abs(a - b).sum() < 0.05 * b.sum()


def test_aperture_image_errors(tmp_path):
    with pytest.raises(SettingsError, match="--aperture-image"):
        DOFSettings(aperture_image=str(tmp_path / "missing.png"))
    with pytest.raises(SettingsError, match="--aperture-image"):
        DOFSettings(aperture_image=str(tmp_path))
    black = _write_aperture(tmp_path / "black.exr", np.zeros((8, 8)))
    with pytest.raises(SettingsError, match="black"):
        apply_lens_dof(np.ones((8, 8, 3), np.float32), np.ones((8, 8), np.float32),
                       np.full((8, 8), 5.0, np.float32), DOFSettings(aperture_image=black))
    with pytest.raises(SettingsError, match="--aperture-image"):
        DOFSettings(aperture_image="")


def test_aperture_image_non_finite_pixels_are_closed(tmp_path):
    m = np.ones((16, 16), np.float32)
    m[3, 3] = np.nan
    m[4, 4] = np.inf
    m[5, 5] = -1.0
    path = _write_aperture(tmp_path / "bad.exr", m)
    img, _ = _point_bokeh(DOFSettings(lens_base_coc_px=64.0, aperture_image=path), coc=16.0)
    assert np.isfinite(img).all() and img.sum() == pytest.approx(100.0, rel=1e-4)


# --------------------------------------------------------------------------- cat's eye

def test_cats_eye_zero_is_off_bit_for_bit():
    rng = np.random.default_rng(5)
    color = rng.random((40, 56, 3), dtype=np.float32)
    coc = (rng.random((40, 56), dtype=np.float32) - 0.4) * 30
    depth = np.ones((40, 56), np.float32)
    np.testing.assert_array_equal(
        apply_lens_dof(color, depth, coc, DOFSettings(cats_eye=0.0)),
        apply_lens_dof(color, depth, coc, DOFSettings()))


def _corner_bokeh(amount, sign=1.0, coc=20.0, h=90, w=160):
    # a highlight near the top-left corner and one at the centre, on a far black background
    color = np.zeros((h, w, 3), np.float32)
    cocs = np.full((h, w), coc, np.float32)
    pts = ((15, 20), (h // 2, w // 2))
    for y, x in pts:
        color[y, x] = 100.0
        cocs[y, x] = sign * coc
    out = apply_lens_dof(color, np.ones((h, w), np.float32), cocs,
                         DOFSettings(lens_base_coc_px=16.0, cats_eye=amount))[..., 0]
    res = []
    for y, x in pts:
        win = out[y - 14:y + 15, x - 14:x + 15].astype(np.float64)
        res.append(_moments(win, 14))
    return res


def test_cats_eye_lemon_toward_the_corners_points_at_the_centre():
    (dy, dx, vy, vx, cxy), centre = _corner_bokeh(1.0)
    (dy0, dx0, vy0, vx0, cxy0), _ = _corner_bokeh(0.0)
    # at the centre the bokeh stays round and in place
    assert abs(centre[0]) < 0.1 and abs(centre[1]) < 0.1
    assert centre[2] == pytest.approx(vy0, rel=0.05) and centre[3] == pytest.approx(vx0, rel=0.05)
    # toward the top-left corner: the far bokeh shifts towards the centre (down-right) and is
    # narrower along the radial direction (the (1, 1) diagonal) than across it
    assert dy > 0.5 and dx > 0.5
    radial = 0.5 * (vy + vx) + cxy
    across = 0.5 * (vy + vx) - cxy
    assert radial < 0.8 * across
    assert vy + vx < 0.9 * (vy0 + vx0)
    # the near field is the point reflection: shifted away from the centre
    (ndy, ndx, _vy, _vx, ncxy), _c = _corner_bokeh(1.0, sign=-1.0)
    assert ndy < -0.5 and ndx < -0.5 and ncxy == pytest.approx(cxy, abs=0.3)


@pytest.mark.parametrize("bad", [-0.1, 1.6, float("nan")])
def test_cats_eye_validated(bad):
    with pytest.raises(SettingsError, match="--cats-eye"):
        DOFSettings(cats_eye=bad)


def test_cats_eye_and_aperture_image_do_not_combine():
    with pytest.raises(SettingsError, match="--cats-eye"):
        DOFSettings(cats_eye=0.5, aperture_image="a.png")


def test_cli_cats_eye_and_aperture_image(tmp_path, frame_file):
    runner = CliRunner()
    star = _write_aperture(tmp_path / "star.exr", np.eye(16) + np.eye(16)[::-1])
    for args, key, value in ((["--cats-eye", "0.7"], "cats_eye", 0.7),
                             (["--aperture-image", star], "aperture_image", star)):
        out = tmp_path / f"{key}.exr"
        r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out), "--fov", "60",
                                "--no-ao", "--fstop", "1.4", "--focus-distance", "3"] + args)
        assert r.exit_code == 0, r.output
        assert json.loads(read_exr(out).parts[0].attribute("ssaopost:settings"))["dof"][key] == value
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "m.exr"), "--fov", "60",
                            "--no-ao", "--aperture-image", str(tmp_path / "nope.png")])
    assert r.exit_code == 2 and "--aperture-image" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "m.exr").exists()


def test_batch_records_every_lens_option(tmp_path, frame_file):
    import shutil

    (tmp_path / "in").mkdir()
    for i in (1, 2):
        shutil.copy(frame_file, tmp_path / "in" / f"shot.{i:04d}.exr")
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "in"), "-o", str(tmp_path / "out"),
                                 "--fov", "60", "--no-ao", "--fstop", "1.4",
                                 "--focus-distance", "3", "--aperture-ratio", "1.5",
                                 "--cats-eye", "0.5", "-j", "1"])
    assert r.exit_code == 0, r.output
    for i in (1, 2):
        rec = json.loads(read_exr(tmp_path / "out" / f"shot.{i:04d}.exr").parts[0].attribute(
            "ssaopost:settings"))["dof"]
        assert rec["aperture_ratio"] == 1.5 and rec["cats_eye"] == 0.5
