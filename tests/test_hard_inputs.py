"""Bad input gets one clear line, a non-zero exit code, no traceback and no output file."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli.main import cli

from ssaopost.errors import InputError, OutputError
from ssaopost.frames.pipeline import process_file
from ssaopost.io.exr import ExrPart, read_exr, write_exr
from ssaopost.settings import AOSettings, CameraSettings, DOFSettings, Settings

FAST = Settings(camera=CameraSettings(fov_deg=60.0), ao=AOSettings(method="hemisphere", radius=0.5, samples=8),
                dof=DOFSettings(method="gather", fstop=2.0, focus_distance=2.5))
FAST_ARGS = ["--fov", "60", "--ao-method", "hemisphere", "--ao-radius", "0.5", "--ao-samples", "8",
             "--dof-method", "gather", "--fstop", "2", "--focus-distance", "2.5"]


@pytest.fixture(scope="module")
def good_bytes(tmp_path_factory):
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    p = write_frame(tmp_path_factory.mktemp("g") / "good.exr", textured(24, 40), depth, normals)
    return p.read_bytes()


def _assert_clean_failure(tmp_path, out):
    assert not out.exists()
    leftovers = [n for n in os.listdir(out.parent) if n.endswith(".tmp.exr")]
    assert leftovers == []


def test_truncated_at_many_offsets(tmp_path, good_bytes):
    out = tmp_path / "out.exr"
    offsets = sorted(set(np.linspace(0, len(good_bytes) - 1, 60).astype(int)))
    for off in offsets:
        p = tmp_path / "trunc.exr"
        p.write_bytes(good_bytes[:off])
        with pytest.raises(InputError) as err:
            process_file(p, out, FAST)
        msg = str(err.value)
        assert str(p) in msg and "\n" not in msg
        _assert_clean_failure(tmp_path, out)


def test_flipped_bytes_in_header_and_pixels(tmp_path, good_bytes):
    rng = np.random.default_rng(7)
    out = tmp_path / "out.exr"
    n_ok = 0
    for k in range(80):
        b = bytearray(good_bytes)
        # first half of the cases hit the header region, the rest anywhere
        hi = 400 if k < 40 else len(b)
        for _ in range(3):
            i = int(rng.integers(4, hi))
            b[i] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / "flip.exr"
        p.write_bytes(bytes(b))
        try:
            process_file(p, out, FAST)
        except (InputError, OutputError) as exc:
            assert "\n" not in str(exc)
            _assert_clean_failure(tmp_path, out)
            continue
        # a flip the format cannot detect (e.g. in an attribute value) still gives finite output
        n_ok += 1
        img = read_exr(out).parts[0]
        rgb = np.stack([img.channel(c) for c in "RGB"], -1)
        assert np.isfinite(rgb).all()
        out.unlink()
    assert n_ok < 80


def test_deep_exr_is_refused(tmp_path):
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(4, 3, 2, "float")
    spec.channelnames = ("R", "Z")
    spec.deep = True
    p = str(tmp_path / "deep.exr")
    o = oiio.ImageOutput.create(p)
    assert o.open(p, spec)
    dd = oiio.DeepData()
    dd.init(spec)
    for px in range(12):
        dd.set_samples(px, 1)
    assert o.write_deep_image(dd)
    o.close()
    with pytest.raises(InputError, match="deep image; flatten it"):
        read_exr(p)


def test_parts_of_different_sizes_are_aligned(tmp_path):
    """A depth part smaller than the colour part: aligned through absolute data windows;
    pixels outside the depth part's window are sky (no AO, far for DOF)."""
    cam = make_camera(40, 24)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    color = ExrPart("rgba", textured(24, 40), ("R", "G", "B", "A"), ("half",) * 4,
                    full_width=40, full_height=24)
    dpart = ExrPart("depth", depth[4:20, 5:35, None].copy(), ("Z",), ("float",), x=5, y=4,
                    full_width=40, full_height=24)
    p = tmp_path / "multi.exr"
    write_exr(p, [color, dpart])
    r = process_file(p, tmp_path / "o.exr", Settings(camera=CameraSettings(fov_deg=60.0),
                                                     ao=AOSettings(method="hemisphere", radius=0.5),
                                                     dof=None))
    out = read_exr(tmp_path / "o.exr")
    assert [q.name for q in out.parts] == ["rgba", "depth"]
    assert (out.parts[1].x, out.parts[1].y, out.parts[1].width) == (5, 4, 30)
    assert any("normals" in w for w in r.warnings)


def test_directory_and_missing_paths(tmp_path):
    with pytest.raises(InputError, match="is a directory"):
        read_exr(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        read_exr(tmp_path / "nope.exr")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can read a mode-000 file")
def test_unreadable_file(tmp_path, good_bytes):
    p = tmp_path / "locked.exr"
    p.write_bytes(good_bytes)
    p.chmod(0)
    with pytest.raises(InputError, match="permission denied"):
        read_exr(p)


def test_output_folder_missing_or_not_writable(tmp_path, good_bytes, monkeypatch):
    src = tmp_path / "in.exr"
    src.write_bytes(good_bytes)
    with pytest.raises(OutputError, match="does not exist"):
        process_file(src, tmp_path / "nodir" / "o.exr", FAST)
    # refused before the input is read (no work done for an output that cannot be written)
    import ssaopost.frames.pipeline as pipeline

    def no_read(*a, **k):
        raise AssertionError("the input was read")
    with monkeypatch.context() as m:
        m.setattr(pipeline, "read_frame", no_read)
        with pytest.raises(OutputError, match="does not exist"):
            process_file(src, tmp_path / "nodir" / "o.exr", FAST)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if m == os.W_OK else real_access(p, m))
    with pytest.raises(OutputError, match="not writable"):
        process_file(src, tmp_path / "o.exr", FAST)


def test_full_disk_leaves_no_output(tmp_path, good_bytes):
    """A file-size limit makes every write past 1 KiB fail, as a full disk does."""
    src = tmp_path / "in.exr"
    src.write_bytes(good_bytes)
    out = tmp_path / "o.exr"
    code = (
        "import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
        "resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024)); "
        "from ssaopost_cli.main import main; sys.argv = ['ssaopost'] + sys.argv[1:]; main()")
    r = subprocess.run([sys.executable, "-c", code, "apply", str(src), "-o", str(out), *FAST_ARGS],
                       capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert str(out) in r.stderr
    _assert_clean_failure(tmp_path, out)


@pytest.mark.parametrize("content, words", [
    (b"", "not an OpenEXR"), (b"GIF89a....", "not an OpenEXR"),
])
def test_cli_bad_inputs_one_line(tmp_path, content, words):
    p = tmp_path / "x.exr"
    p.write_bytes(content)
    r = CliRunner().invoke(cli, ["apply", str(p), "-o", str(tmp_path / "o.exr")])
    assert r.exit_code == 1 and words in r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output


def test_no_colour_or_no_depth(tmp_path):
    from ssaopost.io.exr import write_channels

    write_channels(tmp_path / "nodepth.exr", {"R": np.ones((4, 4)), "G": np.ones((4, 4)), "B": np.ones((4, 4))})
    write_channels(tmp_path / "nocolor.exr", {"Z": np.ones((4, 4))})
    for name, words in (("nodepth.exr", "no depth channel"), ("nocolor.exr", "no colour channels")):
        r = CliRunner().invoke(cli, ["apply", str(tmp_path / name), "-o", str(tmp_path / "o.exr")])
        assert r.exit_code == 1 and words in r.output and "available: " in r.output
        assert not (tmp_path / "o.exr").exists()
