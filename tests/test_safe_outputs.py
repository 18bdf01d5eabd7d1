"""Never publish a broken file, never overwrite what is not ours, never die on one frame.

Each test guards one class of failure found by an adversarial run (issue 24): a full disk, debug
files as outputs, MIP-mapped inputs, non-regular targets, frames that must fail alone, stale
temporaries, publishing without replacing, tracebacks, preset types, camera sidecars, and the
rest of the one-line refusals with their exit codes.
"""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import json
import os
import stat
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli.main import cli

from ssaopost.errors import InputError, OutputError, OutputExistsError, SettingsError
from ssaopost.frames.pipeline import process_file
from ssaopost.io import exr
from ssaopost.io.exr import ExrPart, read_exr, write_channels, write_exr, write_png
from ssaopost.settings import AOSettings, CameraSettings, DOFSettings, OutputSettings, Settings

FAST_ARGS = ["--fov", "60", "--ao-method", "hemisphere", "--ao-radius", "0.5", "--ao-samples", "8",
             "--dof-method", "gather", "--fstop", "2", "--focus-distance", "2.5"]


def fast(**output):
    return Settings(camera=CameraSettings(fov_deg=60.0),
                    ao=AOSettings(method="hemisphere", radius=0.5, samples=8),
                    dof=DOFSettings(method="gather", fstop=2.0, focus_distance=2.5),
                    output=OutputSettings(**output))


def frame(path, w=40, h=24, seed=0):
    cam = make_camera(w, h)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    return write_frame(path, textured(h, w, seed), depth, normals)


def visible(folder):
    return sorted(n for n in os.listdir(folder) if not n.startswith("."))


def hidden(folder):
    return sorted(n for n in os.listdir(folder) if n.startswith("."))


def run(args, **kw):
    return CliRunner().invoke(cli, [str(a) for a in args], **kw)


def one_line_error(r, code):
    assert r.exit_code == code, r.output
    assert "Traceback" not in r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    lines = [ln for ln in r.output.strip().splitlines() if not ln.startswith(("Usage:", "Try "))
             and ln.strip()]
    assert len(lines) == 1, r.output
    return lines[0]


def parts_for_write(h=64, w=48):
    rng = np.random.default_rng(5)
    return [ExrPart(None, rng.random((h, w, 3), dtype=np.float32), ("R", "G", "B"),
                    ("float",) * 3, full_width=w, full_height=h)]


# --------------------------------------------------------------------------- 1. full disk

class Injector:
    """Wraps OpenImageIO's ImageOutput so that its ``at``-th call (open, write_scanlines,
    write_image or close, counted over every file written) fails (``mode='fail'``: returns
    False, as OpenImageIO does when it notices) or lies (``mode='lie'``: returns True but what
    was written from that call on is lost, as OpenImageIO 3.2 did on a full tmpfs)."""

    METHODS = ("open", "write_scanlines", "write_image", "close")

    def __init__(self, monkeypatch, at=None, mode="fail"):
        self.at, self.mode, self.calls = at, mode, 0
        self.names, self.cut = {}, {}
        cls = exr.oiio.ImageOutput
        for name in self.METHODS:
            monkeypatch.setattr(cls, name, self._wrap(getattr(cls, name), name))

    def _wrap(self, real, name):
        inj = self

        def method(out, *args):
            if name == "open":
                inj.names[id(out)] = args[0]
            path = inj.names.get(id(out))
            k = inj.calls
            inj.calls += 1
            if k == inj.at and inj.mode == "fail":
                if name == "close":
                    real(out)
                return False
            if k == inj.at and inj.mode == "lie" and path and path not in inj.cut:
                inj.cut[path] = os.path.getsize(path) if os.path.exists(path) else 0
            res = real(out, *args)
            if name == "close" and path in inj.cut:
                os.truncate(path, inj.cut[path])
            return res
        return method


def full_disk(monkeypatch):
    """Every os-level write of ours (the disk-full probe) fails with ENOSPC."""
    def no_space(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(exr.os, "pwrite", no_space)


def _count_calls(monkeypatch, fn):
    with monkeypatch.context() as m:
        inj = Injector(m)
        fn()
    return inj.calls


def _debug_frame(tmp_path):
    src = frame(tmp_path / "in.exr")
    return src, fast(debug_dir=str(tmp_path / "dbg"))


@pytest.mark.parametrize("mode", ["fail", "lie"])
def test_a_full_disk_at_any_write_call_of_a_frame_publishes_nothing(tmp_path, monkeypatch, mode):
    """Every OpenImageIO call of a frame with debug images (EXR output, debug EXRs, PNGs)
    failing or silently losing data: the frame fails with one line saying the disk is full,
    and no file, output or debug, appears (no temporary is left)."""
    monkeypatch.setattr(exr, "READ_BAND_ROWS", 16)     # several write_scanlines calls per file
    src, settings = _debug_frame(tmp_path)
    out = tmp_path / "out" / "o.exr"
    out.parent.mkdir()
    n = _count_calls(monkeypatch, lambda: process_file(src, tmp_path / "count.exr", settings))
    assert n >= 15
    for k in range(n):
        for p in list((tmp_path / "dbg").iterdir()):
            p.unlink()
        with monkeypatch.context() as m:
            Injector(m, at=k, mode=mode)
            full_disk(m)
            with pytest.raises(OutputError) as err:
                process_file(src, out, settings)
        msg = str(err.value)
        assert "disk is full" in msg and "\n" not in msg, (k, msg)
        assert os.listdir(out.parent) == [] and os.listdir(tmp_path / "dbg") == [], k


@pytest.mark.parametrize("kind", ["exr", "png"])
def test_a_lost_tail_is_caught_without_trusting_the_writer(tmp_path, monkeypatch, kind):
    """The writer reports success but the file lacks its end (not a full disk here): refused
    as incomplete, and a good earlier output is not replaced under --overwrite."""
    dest = tmp_path / f"o.{kind}"
    write = ((lambda o: write_exr(dest, parts_for_write(), overwrite=o)) if kind == "exr" else
             (lambda o: write_png(dest, np.random.default_rng(1).random((40, 30, 3)), overwrite=o)))
    write(False)
    good = dest.read_bytes()
    n = _count_calls(monkeypatch, lambda: write(True))
    for k in range(n):
        with monkeypatch.context() as m:
            Injector(m, at=k, mode="lie")
            with pytest.raises(OutputError, match="incomplete") as err:
                write(True)
        assert "\n" not in str(err.value)
        assert dest.read_bytes() == good and hidden(tmp_path) == []


def test_fsync_and_close_failures_are_errors(tmp_path, monkeypatch):
    dest = tmp_path / "o.exr"
    with monkeypatch.context() as m:
        def fsync(fd):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        m.setattr(exr.os, "fsync", fsync)
        with pytest.raises(OutputError, match="disk is full"):
            write_exr(dest, parts_for_write())
    with monkeypatch.context() as m:
        def fsync(fd):
            raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))
        m.setattr(exr.os, "fsync", fsync)
        with pytest.raises(OutputError, match="quota"):
            write_png(tmp_path / "o.png", np.zeros((4, 4, 3)))
    assert os.listdir(tmp_path) == []


def _tmpfs(path, size):
    path.mkdir(exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                       capture_output=True)
    return r.returncode == 0


def _umount(path):
    subprocess.run(["umount", str(path)], check=True)


@pytest.fixture
def tmpfs_ok(tmp_path):
    if os.geteuid() != 0 or not _tmpfs(tmp_path / "probe", 65536):
        pytest.skip("needs root and tmpfs mounts (the injected ENOSPC tests always run)")
    _umount(tmp_path / "probe")


def test_a_real_nearly_full_disk_never_publishes_a_broken_file(tmp_path, tmpfs_ok):
    """Small tmpfs mounts around the output's size (one page short, as in the report, and
    others): EXR, debug EXR and PNG either come out whole or not at all."""
    parts = parts_for_write(256, 200)
    ref = tmp_path / "ref.exr"
    write_exr(ref, parts)
    size = ref.stat().st_size
    png = np.random.default_rng(2).random((300, 300, 3))
    write_png(tmp_path / "ref.png", png)
    png_size = (tmp_path / "ref.png").stat().st_size
    mnt = tmp_path / "mnt"
    page = 4096
    cases = [("exr", s) for s in range(page, size + 3 * page, max(page, size // 12 // page * page))]
    cases += [("exr", (size // page + k) * page) for k in (-1, 0, 1, 2, 8)]
    cases += [("png", s) for s in range(page, png_size + 2 * page, page * 8)]
    failed = 0
    for kind, mount_size in cases:
        assert _tmpfs(mnt, mount_size)
        try:
            dest = mnt / f"o.{kind}"
            try:
                if kind == "exr":
                    write_channels(dest, {"R": parts[0].pixels[..., 0], "G": parts[0].pixels[..., 1],
                                          "B": parts[0].pixels[..., 2]}, overwrite=False)
                else:
                    write_png(dest, png, overwrite=False)
            except OutputError as exc:
                failed += 1
                assert "disk is full" in str(exc), (kind, mount_size, str(exc))
                assert os.listdir(mnt) == [], (kind, mount_size)
            else:
                assert os.listdir(mnt) == [dest.name]
                if kind == "exr":
                    np.testing.assert_array_equal(read_exr(dest).parts[0].pixels, parts[0].pixels)
                else:
                    assert exr._read_back(str(dest)) is None
        finally:
            _umount(mnt)
    assert 0 < failed < len(cases)


def test_cli_on_a_disk_one_page_short(tmp_path, tmpfs_ok):
    """The reported case: apply exits 1 saying the disk is full; batch counts the frame failed
    and a rerun on a disk with room writes it (it is not skipped)."""
    src = tmp_path / "in"
    src.mkdir()
    frame(src / "f.0001.exr", 160, 120)
    ok = tmp_path / "ok"
    ok.mkdir()
    assert run(["apply", src / "f.0001.exr", "-o", ok / "f.0001.exr", *FAST_ARGS]).exit_code == 0
    size = (ok / "f.0001.exr").stat().st_size
    mnt = tmp_path / "mnt"
    assert _tmpfs(mnt, (size - 1) // 4096 * 4096)
    try:
        r = run(["apply", src / "f.0001.exr", "-o", mnt / "out.exr", *FAST_ARGS])
        assert "disk is full" in one_line_error(r, 1)
        assert os.listdir(mnt) == []
        r = run(["batch", src, "-o", mnt / "post", "-j", "1", *FAST_ARGS])
        assert r.exit_code == 3 and "disk is full" in r.output and "1 failed" in r.output
        assert os.listdir(mnt / "post") == []
    finally:
        _umount(mnt)
    r = run(["batch", src, "-o", mnt / "post", "-j", "1", *FAST_ARGS])   # mnt is a plain dir now
    assert r.exit_code == 0 and "1 written" in r.output


# --------------------------------------------------------------------------- 2. debug outputs

def test_debug_files_are_outputs_and_never_the_input(tmp_path):
    renders = tmp_path / "renders"
    renders.mkdir()
    shot_ao = frame(renders / "shot.ao.exr")
    before = shot_ao.read_bytes()
    # shot.exr's AO image would be renders/shot.ao.exr: the input itself
    r = run(["apply", shot_ao, "-o", tmp_path / "shot.exr", "--debug-dir", renders, *FAST_ARGS,
             "--overwrite"])
    assert "is the input file" in one_line_error(r, 1)
    assert shot_ao.read_bytes() == before and not (tmp_path / "shot.exr").exists()
    # an existing debug file (the user's) is not replaced without --overwrite, nor is anything
    # written for the frame; with --overwrite it is
    dbg = tmp_path / "dbg"
    dbg.mkdir()
    (dbg / "out.coc.png").write_bytes(b"mine")
    r = run(["apply", shot_ao, "-o", tmp_path / "out.exr", "--debug-dir", dbg, *FAST_ARGS])
    assert "out.coc.png: exists; pass --overwrite" in one_line_error(r, 1)
    assert visible(dbg) == ["out.coc.png"] and (dbg / "out.coc.png").read_bytes() == b"mine"
    assert not (tmp_path / "out.exr").exists()
    r = run(["apply", shot_ao, "-o", tmp_path / "out.exr", "--debug-dir", dbg, *FAST_ARGS,
             "--overwrite"])
    assert r.exit_code == 0, r.output
    assert exr._verify_png(str(dbg / "out.coc.png"), os.open(dbg / "out.coc.png", os.O_RDONLY)) is None
    assert len(visible(dbg)) == 4


def test_batch_refuses_debug_files_that_are_inputs_and_resumes_without_replacing(tmp_path):
    renders = tmp_path / "renders"
    renders.mkdir()
    frame(renders / "a.exr")
    frame(renders / "a.ao.exr", seed=1)
    before = {n: (renders / n).read_bytes() for n in visible(renders)}
    r = run(["batch", renders, "-o", tmp_path / "out", "--debug-dir", renders, *FAST_ARGS])
    assert "a.ao.exr" in one_line_error(r, 1) and "debug" in r.output
    assert {n: (renders / n).read_bytes() for n in visible(renders)} == before
    assert not (tmp_path / "out").exists() or visible(tmp_path / "out") == []
    # resume: the output exists, one debug image is missing, one is the user's own file
    dbg = tmp_path / "dbg"
    (renders / "a.ao.exr").unlink()
    r = run(["batch", renders, "-o", tmp_path / "out", "--debug-dir", dbg, "-j", "1", *FAST_ARGS])
    assert r.exit_code == 0, r.output
    (dbg / "a.coc.png").unlink()
    (dbg / "a.ao.png").write_bytes(b"mine")
    out_before = (tmp_path / "out" / "a.exr").read_bytes()
    r = run(["batch", renders, "-o", tmp_path / "out", "--debug-dir", dbg, "-j", "1", *FAST_ARGS])
    assert r.exit_code == 0, r.output
    assert (dbg / "a.ao.png").read_bytes() == b"mine" and (dbg / "a.coc.png").exists()
    assert (tmp_path / "out" / "a.exr").read_bytes() == out_before


def test_every_output_is_checked_before_any_work(tmp_path, monkeypatch):
    import ssaopost.frames.pipeline as pipeline

    src = frame(tmp_path / "in.exr")
    dbg = tmp_path / "dbg"
    dbg.mkdir()
    (dbg / "o.ao.exr").write_bytes(b"x")

    def no_read(*a, **k):
        raise AssertionError("the input was read")
    monkeypatch.setattr(pipeline, "read_frame", no_read)
    with pytest.raises(OutputExistsError, match="o.ao.exr"):
        process_file(src, tmp_path / "o.exr", fast(debug_dir=str(dbg)))
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")
    with pytest.raises(OutputError, match="debug folder"):
        process_file(src, tmp_path / "o.exr", fast(debug_dir=str(blocker / "dbg")))


# --------------------------------------------------------------------------- 3. MIP maps

def _levels(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    n = 0
    while inp.seek_subimage(0, n):
        n += 1
    inp.close()
    return n


def test_a_mipmapped_input_gives_a_single_level_output(tmp_path):
    import OpenImageIO as oiio

    flat = read_exr(frame(tmp_path / "flat.exr", 64, 32)).parts[0]
    buf = oiio.ImageBuf(np.ascontiguousarray(flat.pixels))
    spec = buf.specmod()
    spec.channelnames = flat.channel_names
    tex = str(tmp_path / "tex.exr")
    assert oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, tex, oiio.ImageSpec())
    assert _levels(tex) > 1
    process_file(tex, tmp_path / "o.exr", fast())
    assert _levels(tmp_path / "o.exr") == 1
    assert exr._read_back(str(tmp_path / "o.exr")) is None
    fd = os.open(tmp_path / "o.exr", os.O_RDONLY)
    assert exr._verify_exr(str(tmp_path / "o.exr"), fd) is None
    os.close(fd)


def test_a_file_declaring_levels_it_lacks_fails_verification(tmp_path):
    """What the old code wrote for a texture: its header (7 MIP levels), only level 0."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(np.random.default_rng(0).random((64, 64, 3), dtype=np.float32))
    tex = str(tmp_path / "tex.exr")
    assert oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, tex, oiio.ImageSpec())
    inp = oiio.ImageInput.open(tex)
    spec = inp.spec()
    data = inp.read_image(0, 0, 0, 3, "float")
    inp.close()
    p = str(tmp_path / "bad.exr")
    out = oiio.ImageOutput.create(p)
    assert out.open(p, spec) and out.write_image(data)
    out.close()
    assert _levels(p) == 7
    fd = os.open(p, os.O_RDONLY)
    assert "missing" in exr._verify_exr(p, fd)
    os.close(fd)


@pytest.mark.parametrize("layout", ["scanline", "tiled", "multipart", "decreasing", "none"])
def test_verification_accepts_whole_files_and_refuses_every_cut(tmp_path, layout):
    rng = np.random.default_rng(0)
    a = rng.random((70, 50, 2), dtype=np.float32)
    if layout == "multipart":
        parts = [ExrPart("a", a, ("R", "G"), ("half", "float"), full_width=50, full_height=70),
                 ExrPart("b", a[:30, :20] + 1, ("Z", "V"), ("float", "float"), x=3, y=4,
                         full_width=50, full_height=70)]
    else:
        p = ExrPart(None, a, ("R", "G"), ("half", "float"), x=-5, y=7)
        if layout == "tiled":
            p = dataclasses.replace(p, tile_width=16, tile_height=16)
        if layout == "decreasing":
            p.attributes.append(("openexr:lineOrder", "string", "decreasingY"))
        if layout == "none":
            p.attributes.append(("compression", "string", "none"))
        parts = [p]
    dest = tmp_path / "whole.exr"
    write_exr(dest, parts)
    data = dest.read_bytes()
    fd = os.open(dest, os.O_RDONLY)
    assert exr._verify_exr(str(dest), fd) is None
    os.close(fd)
    cut = tmp_path / "cut.exr"
    for n in sorted(set(np.linspace(0, len(data) - 1, 40).astype(int))):
        cut.write_bytes(data[:n])
        fd = os.open(cut, os.O_RDONLY)
        assert exr._verify_exr(str(cut), fd) is not None, n
        os.close(fd)


# --------------------------------------------------------------------------- 4. non-regular

def _nodes(tmp_path):
    fifo = tmp_path / "fifo.exr"
    os.mkfifo(fifo)
    folder = tmp_path / "dir.exr"
    folder.mkdir()
    target = tmp_path / "target.exr"
    target.write_bytes(b"keep")
    link = tmp_path / "link.exr"
    link.symlink_to(target)
    nodes = {"fifo": fifo, "dir": folder, "symlink": link}
    try:   # a device node of our own (never /dev/null: the old code replaced it by a file)
        os.mknod(tmp_path / "null.exr", stat.S_IFCHR | 0o666, os.makedev(1, 3))
        nodes["chardev"] = tmp_path / "null.exr"
    except (PermissionError, OSError):
        pass
    return nodes


@pytest.mark.parametrize("kind", ["fifo", "dir", "symlink", "chardev"])
def test_overwrite_replaces_regular_files_only(tmp_path, kind):
    src = frame(tmp_path / "in.exr")
    nodes = _nodes(tmp_path)
    if kind not in nodes:
        pytest.skip("making a device node needs root")
    node = nodes[kind]
    mode = os.lstat(node).st_mode
    r = run(["apply", src, "-o", node, "--overwrite", *FAST_ARGS])
    assert "not a regular file" in one_line_error(r, 1)
    assert os.lstat(node).st_mode == mode
    assert (tmp_path / "target.exr").read_bytes() == b"keep"
    with pytest.raises(OutputError, match="not a regular file"):
        write_channels(node, {"Y": np.zeros((2, 2))}, overwrite=True)


def test_a_fifo_input_is_refused_without_waiting(tmp_path):
    fifo = tmp_path / "in.exr"
    os.mkfifo(fifo)
    errors = []
    t = threading.Thread(target=lambda: errors.append(_refusal(fifo)), daemon=True)
    t.start()
    t.join(10)
    if t.is_alive():
        with open(fifo, "wb"):   # unblock the reader
            pass
        t.join(10)
        pytest.fail("reading a FIFO input blocked")
    assert "FIFO" in errors[0] and "not a regular file" in errors[0]
    r = run(["apply", fifo, "-o", tmp_path / "o.exr", *FAST_ARGS])
    assert "FIFO" in one_line_error(r, 1)


def _refusal(path):
    try:
        read_exr(path)
    except InputError as exc:
        return str(exc)
    return "read"


# --------------------------------------------------------------------------- 5. frames fail alone

def _outside_frame(path):
    w, h = 40, 24
    cam = make_camera(w, h)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (0, 0, 1))])
    px = np.concatenate([textured(h, w), depth[..., None]], axis=-1)
    part = ExrPart(None, px, ("R", "G", "B", "A", "Z"), ("half",) * 4 + ("float",), x=500, y=0,
                   full_width=w, full_height=h)
    write_exr(path, [part])
    return path


def test_a_data_window_outside_the_display_window_is_a_one_line_failure(tmp_path):
    p = _outside_frame(tmp_path / "out_of_view.exr")
    with pytest.raises(InputError, match="entirely outside the display window"):
        process_file(p, tmp_path / "o.exr", fast())
    r = run(["apply", p, "-o", tmp_path / "o.exr", *FAST_ARGS])
    assert "outside the display window" in one_line_error(r, 1)


@pytest.mark.parametrize("mode", [["-j", "1"], ["-j", "2"], ["-j", "2", "--isolate"]])
def test_the_batch_goes_on_past_a_bad_frame(tmp_path, mode):
    src = tmp_path / "in"
    src.mkdir()
    frame(src / "s.0001.exr")
    _outside_frame(src / "s.0002.exr")
    frame(src / "s.0003.exr", seed=3)
    r = run(["batch", src, "-o", tmp_path / "out", *mode, *FAST_ARGS])
    assert r.exit_code == 3, r.output
    assert "2 written" in r.output and "1 failed" in r.output and "s.0002.exr" in r.output
    assert "Traceback" not in r.output
    assert visible(tmp_path / "out") == ["s.0001.exr", "s.0003.exr"]


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_an_unexpected_exception_fails_its_frame_only(tmp_path, monkeypatch, jobs):
    import ssaopost.frames.batch as batch

    src = tmp_path / "in"
    src.mkdir()
    for k in (1, 2, 3):
        frame(src / f"s.{k:04d}.exr", seed=k)
    real = batch.process_file

    def buggy(inp, *a, **k):
        if inp.endswith("s.0002.exr"):
            raise ValueError("valid_rect (0, 0, 0, 0) must satisfy ...")
        return real(inp, *a, **k)
    monkeypatch.setattr(batch, "process_file", buggy)
    r = run(["batch", src, "-o", tmp_path / "out", "-j", jobs, *FAST_ARGS])
    assert r.exit_code == 3, r.output
    assert "internal error (ValueError" in r.output and "2 written" in r.output


# --------------------------------------------------------------------------- 6. stale temporaries

def test_a_locked_temporary_is_never_removed_however_old(tmp_path):
    """Batch A is paused (SIGSTOP) mid-write: its temporary is old but still locked; batch B
    leaves it. Once A is gone (the lock released), the next batch removes it."""
    src = tmp_path / "in"
    src.mkdir()
    frame(src / "s.0001.exr")
    out = tmp_path / "out"
    out.mkdir()
    tmp = out / ".s.0001.abcd1234.tmp.exr"
    tmp.write_bytes(b"half written by A")
    fd = os.open(tmp, os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    old = time.time() - 3600
    os.utime(tmp, (old, old))
    try:
        r = run(["batch", src, "-o", out, "-j", "1", *FAST_ARGS, "--overwrite"])
        assert r.exit_code == 0, r.output
        assert tmp.exists()
    finally:
        os.close(fd)
    r = run(["batch", src, "-o", out, "-j", "1", *FAST_ARGS, "--overwrite"])
    assert r.exit_code == 0 and not tmp.exists()


@pytest.mark.parametrize("how", ["temp removed", "rename fails"])
def test_a_failed_publish_fails_its_frame_not_the_batch(tmp_path, monkeypatch, how):
    src = tmp_path / "in"
    src.mkdir()
    for k in (1, 2, 3):
        frame(src / f"s.{k:04d}.exr", seed=k)
    out = tmp_path / "out"
    if how == "temp removed":   # another process deleted the temporary while it was written
        real_close = exr.oiio.ImageOutput.close
        names = {}
        real_open = exr.oiio.ImageOutput.open

        def open_(o, name, *a):
            names[id(o)] = name
            return real_open(o, name, *a)

        def close(o):
            ok = real_close(o)
            name = names.get(id(o), "")
            if ".s.0002." in name and os.path.exists(name):
                os.unlink(name)
            return ok
        monkeypatch.setattr(exr.oiio.ImageOutput, "open", open_)
        monkeypatch.setattr(exr.oiio.ImageOutput, "close", close)
    else:
        real_publish = exr._link_no_replace

        def publish(tmp, final):
            if final.endswith("s.0002.exr"):
                raise OSError(errno.EIO, os.strerror(errno.EIO))
            return real_publish(tmp, final)
        monkeypatch.setattr(exr, "_link_no_replace", publish)
    r = run(["batch", src, "-o", out, "-j", "1", *FAST_ARGS])
    assert r.exit_code == 3, r.output
    assert "2 written" in r.output and "1 failed" in r.output and "Traceback" not in r.output
    assert visible(out) == ["s.0001.exr", "s.0003.exr"] and hidden(out) == []


# --------------------------------------------------------------------------- 7. no replace

@pytest.mark.parametrize("fs", ["renameat2", "link", "no links"])
def test_an_output_that_appears_meanwhile_is_never_replaced(tmp_path, monkeypatch, fs):
    if fs != "renameat2":
        monkeypatch.setattr(exr, "_renameat2_noreplace", lambda a, b: False)
    if fs == "no links":
        def no_link(*a, **k):
            raise OSError(errno.EPERM, os.strerror(errno.EPERM))
        monkeypatch.setattr(exr.os, "link", no_link)
    dest = tmp_path / "o.exr"
    real_close = exr.oiio.ImageOutput.close

    def close_while_another_batch_finishes(o):
        ok = real_close(o)
        if not dest.exists():
            dest.write_bytes(b"the other batch's frame")
        return ok
    with monkeypatch.context() as m:
        m.setattr(exr.oiio.ImageOutput, "close", close_while_another_batch_finishes)
        with pytest.raises(OutputExistsError, match="appeared while"):
            write_exr(dest, parts_for_write())
    assert dest.read_bytes() == b"the other batch's frame" and hidden(tmp_path) == []
    write_exr(dest, parts_for_write(), overwrite=True)          # --overwrite replaces it
    assert read_exr(dest).parts[0].width == 48 and hidden(tmp_path) == []
    write_exr(tmp_path / "new.exr", parts_for_write())            # and a new name just appears
    assert read_exr(tmp_path / "new.exr").parts[0].height == 64


def test_a_batch_frame_finished_by_another_batch_meanwhile_is_kept(tmp_path, monkeypatch):
    src = tmp_path / "in"
    src.mkdir()
    frame(src / "s.0001.exr")
    out = tmp_path / "out"
    out.mkdir()
    real_close = exr.oiio.ImageOutput.close

    def close(o):
        ok = real_close(o)
        if not (out / "s.0001.exr").exists():
            (out / "s.0001.exr").write_bytes(b"B's")
        return ok
    monkeypatch.setattr(exr.oiio.ImageOutput, "close", close)
    r = run(["batch", src, "-o", out, "-j", "1", *FAST_ARGS])
    assert r.exit_code == 0 and "1 skipped" in r.output, r.output
    assert (out / "s.0001.exr").read_bytes() == b"B's" and hidden(out) == []


# --------------------------------------------------------------------------- 8, 9. no tracebacks

def test_a_non_utf8_output_name_is_refused_before_any_work(tmp_path, monkeypatch):
    import ssaopost.frames.pipeline as pipeline

    src = frame(tmp_path / "in.exr")
    bad = os.fsdecode(os.fsencode(str(tmp_path)) + b"/caf\xe9.exr")

    def no_read(*a, **k):
        raise AssertionError("the input was read")
    monkeypatch.setattr(pipeline, "read_frame", no_read)
    r = run(["apply", src, "-o", bad, *FAST_ARGS])
    assert "not valid UTF-8" in one_line_error(r, 1) and "\\xe9" in r.output
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--debug-dir", bad[:-4], *FAST_ARGS])
    assert "not valid UTF-8" in one_line_error(r, 1)
    assert visible(tmp_path) == ["in.exr"]
    monkeypatch.undo()
    os.link(src, bad)                                  # and as an input
    r = run(["apply", bad, "-o", tmp_path / "o.exr", *FAST_ARGS])
    assert "not valid UTF-8" in one_line_error(r, 1)


def test_a_fifo_focus_curve_is_refused_without_waiting(tmp_path):
    src = frame(tmp_path / "s.0001.exr")
    fifo = tmp_path / "curve.csv"
    os.mkfifo(fifo)
    result = {}
    t = threading.Thread(target=lambda: result.update(r=run(
        ["batch", src, "-o", tmp_path / "out", "--focus-curve", fifo, *FAST_ARGS[:8]])), daemon=True)
    t.start()
    t.join(20)
    if t.is_alive():
        with open(fifo, "w"):
            pass
        t.join(10)
        pytest.fail("a FIFO focus curve blocked")
    assert "not a regular file" in one_line_error(result["r"], 1)


@pytest.mark.parametrize("text, key", [
    ("fstop = 1979-05-27", "fstop"), ("no-ao = 5", "no-ao"), ("debug-dir = 5", "debug-dir"),
    ("fstop = true", "fstop"), ("ao-samples = 3.7", "ao-samples"), ("ao-seed = true", "ao-seed"),
    ("overwrite = \"yes\"", "overwrite"), ("ao-denoise = 1", "ao-denoise"),
    ("depth-kind = 3", "depth-kind"), ("focus-pixel = [true, 2]", "focus-pixel"),
    ("ao-radius = [1, 2]", "ao-radius"), ("max-coc = {a = 1}", "max-coc"),
    ("fov = 1979-05-27T07:32:00", "fov"), ("camera = 1", "camera"),
])
def test_preset_values_of_the_wrong_type_are_usage_errors(tmp_path, text, key):
    cfg = tmp_path / "p.toml"
    cfg.write_text(text + "\n")
    src = frame(tmp_path / "in.exr")
    for cmd in (["apply", src, "-o", tmp_path / "o.exr"], ["batch", src, "-o", tmp_path / "out"]):
        r = run([*cmd, "--config", cfg])
        assert r.exit_code == 2, (cmd[0], r.output)
        assert f"'{key}'" in r.output and "Traceback" not in r.output
    assert visible(tmp_path) == ["in.exr", "p.toml"]


def test_batch_preset_types_and_good_presets(tmp_path):
    src = frame(tmp_path / "in.exr")
    for text, key in (("jobs = 2.5", "jobs"), ("isolate = 1", "isolate"), ("frames = [1, true]", "frames")):
        cfg = tmp_path / "p.toml"
        cfg.write_text(text + "\n")
        r = run(["batch", src, "-o", tmp_path / "out", "--config", cfg])
        assert r.exit_code == 2 and f"'{key}'" in r.output, r.output
    cfg.write_text("fstop = 4\nao-samples = 8\nfocus-pixel = [3, 2]\nao-method = \"hemisphere\"\n"
                   "ao-radius = 1\nfov = 60\ndof-method = \"gather\"\n")
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--config", cfg])
    assert r.exit_code == 0, r.output


def test_non_utf8_and_fifo_presets_are_usage_errors(tmp_path):
    src = frame(tmp_path / "in.exr")
    cfg = tmp_path / "p.toml"
    cfg.write_bytes(b"fstop = 4\n# caf\xe9\n")
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--config", cfg])
    assert r.exit_code == 2 and "not UTF-8" in r.output and "Traceback" not in r.output
    fifo = tmp_path / "p2.toml"
    os.mkfifo(fifo)
    result = {}
    t = threading.Thread(target=lambda: result.update(
        r=run(["apply", src, "-o", tmp_path / "o.exr", "--config", fifo])), daemon=True)
    t.start()
    t.join(20)
    if t.is_alive():
        with open(fifo, "wb"):
            pass
        t.join(10)
        pytest.fail("a FIFO preset blocked")
    assert result["r"].exit_code == 2 and "not a regular file" in result["r"].output


# --------------------------------------------------------------------------- 10. camera sidecars

BAD_CAMERAS = [
    ({"fstop": "abc"}, "fstop"), ({"fstop": -1}, "fstop"), ({"fstop": 0}, "fstop"),
    ({"fstop": float("nan")}, "fstop"), ({"fstop": True}, "fstop"),
    ({"focal_length_mm": -50}, "focal_length_mm"), ({"focal_length_mm": 0}, "focal_length_mm"),
    ({"focal_length_mm": 1e308}, "focal_length_mm"), ({"focal_length_mm": "50mm"}, "focal_length_mm"),
    ({"sensor_width_mm": -36}, "sensor_width_mm"), ({"sensor_width_mm": [36]}, "sensor_width_mm"),
    ({"fov_deg": 500}, "fov_deg"), ({"fov_deg": 180}, "fov_deg"), ({"fov_deg": 0}, "fov_deg"),
    ({"fov_deg": float("inf")}, "fov_deg"), ({"focus_distance": -2}, "focus_distance"),
    ({"focus_distance": 0}, "focus_distance"), ({"depth_kind": "weird"}, "depth_kind"),
    ({"depth_kind": 3}, "depth_kind"), ({"world_to_camera": [[1, 0, 0], [0, 1, 0]]}, "world_to_camera"),
    ({"world_to_camera": "identity"}, "world_to_camera"),
    ({"world_to_camera": [[0] * 4] * 4}, "world_to_camera"),
    ({"camera_to_world": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 5, 1]]}, "camera_to_world"),
    ({"camera_to_world": [[1, 0, 0, float("nan")]] * 4}, "camera_to_world"),
    ({"camera": {"fov_deg": -3}}, "fov_deg"),
]


@pytest.mark.parametrize("data, key", BAD_CAMERAS)
def test_invalid_camera_sidecars_are_usage_errors(tmp_path, data, key):
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(data))
    src = frame(tmp_path / "in.exr")
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--camera", cam, *FAST_ARGS[2:]])
    line = one_line_error(r, 2)
    assert "cam.json" in line and key in line and ("must be" in line), line
    assert not (tmp_path / "o.exr").exists()
    r = run(["batch", src, "-o", tmp_path / "out", "--camera", cam, *FAST_ARGS[2:]])
    assert r.exit_code == 2 and key in r.output


def test_camera_sidecar_problems_are_usage_errors_before_any_frame(tmp_path):
    src = frame(tmp_path / "in.exr")
    for name, content in (("missing.json", None), ("bad.json", "{not json"), ("list.json", "[1]")):
        cam = tmp_path / name
        if content is not None:
            cam.write_text(content)
        r = run(["apply", src, "-o", tmp_path / "o.exr", "--camera", cam, *FAST_ARGS[2:]])
        assert name in one_line_error(r, 2)
    fifo = tmp_path / "cam.json"
    os.mkfifo(fifo)
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--camera", fifo, *FAST_ARGS[2:]])
    assert "not a regular file" in one_line_error(r, 2)
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"fov_deg": 60, "fstop": 2.8, "focus_distance": None,
                                "depth_kind": "planar", "camera_to_world": np.eye(4).tolist()}))
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--camera", good, *FAST_ARGS[2:8]])
    assert r.exit_code == 0, r.output


# --------------------------------------------------------------------------- 11. the rest

@pytest.mark.parametrize("name", ["out.png", "out.jpg", "out", "out.exr.tmp"])
def test_the_output_must_be_an_exr_name(tmp_path, name):
    src = frame(tmp_path / "in.exr")
    r = run(["apply", src, "-o", tmp_path / name, *FAST_ARGS])
    assert ".exr" in one_line_error(r, 1)
    assert visible(tmp_path) == ["in.exr"] and hidden(tmp_path) == []


def test_a_uint_channel_among_float_ones_is_refused_before_the_kernels(tmp_path):
    w, h = 40, 24
    cam = make_camera(w, h)
    depth, _n = trace_planes(cam, [((0, 0, -3.0), (0, 0, 1))])
    import OpenImageIO as oiio

    p = tmp_path / "uint.exr"           # as another tool writes it: OpenImageIO converts
    spec = oiio.ImageSpec(w, h, 4, "float")
    spec.channelnames = ("R", "G", "B", "Z")
    spec.channelformats = (oiio.TypeDesc("half"),) * 3 + (oiio.TypeDesc("uint"),)
    out = oiio.ImageOutput.create(str(p))
    assert out.open(str(p), spec)
    px = np.concatenate([np.ones((h, w, 3)), np.round(depth * 100)[..., None]], -1)
    assert out.write_image(px.astype(np.float32))
    out.close()
    assert "uint" in read_exr(p).parts[0].channel_formats

    def before_kernels():
        raise AssertionError("the kernels started")
    with pytest.raises(InputError, match="mixes uint channels") as err:
        process_file(p, tmp_path / "o.exr", fast(), before_kernels=before_kernels)
    assert str(p) in str(err.value)
    r = process_file(p, tmp_path / "o.exr", fast(flatten=True))    # --flatten leaves it out
    assert any("uint" in w for w in r.warnings)


def test_an_unwritable_debug_dir_is_refused_before_any_work(tmp_path):
    src_dir = tmp_path / "in"
    src_dir.mkdir()
    src = frame(src_dir / "s.0001.exr")
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--debug-dir", blocker / "dbg", *FAST_ARGS])
    assert "debug folder" in one_line_error(r, 1)
    assert not (tmp_path / "o.exr").exists()
    r = run(["batch", src_dir, "-o", tmp_path / "out", "--debug-dir", blocker / "dbg", *FAST_ARGS])
    assert "debug folder" in one_line_error(r, 1)
    assert not (tmp_path / "out").exists() or visible(tmp_path / "out") == []


def test_a_huge_focal_length_is_an_invalid_focal_length(tmp_path):
    src = frame(tmp_path / "in.exr")
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--focal-length", "1e308"])
    assert "--focal-length" in one_line_error(r, 2)
    with pytest.raises(SettingsError, match="focal length"):
        process_file(src, tmp_path / "o.exr", Settings(
            camera=CameraSettings(focal_length_mm=1e6, sensor_width_mm=1e-305), ao=None, dof=None))


def test_exit_codes_follow_the_readme(tmp_path, monkeypatch):
    import ssaopost.frames.pipeline as pipeline

    src = frame(tmp_path / "in.exr")
    # a directory as input: an input error, exit 1
    r = run(["apply", tmp_path, "-o", tmp_path / "o.exr", *FAST_ARGS])
    assert "is a directory" in one_line_error(r, 1)
    # a focus pixel outside the image: a usage error, exit 2, before the pixels are read
    real = pipeline.read_frame

    def no_read(*a, **k):
        raise AssertionError("the input was read")
    monkeypatch.setattr(pipeline, "read_frame", no_read)
    r = run(["apply", src, "-o", tmp_path / "o.exr", "--focus-pixel", "400,3", "--no-ao"])
    assert "--focus-pixel" in one_line_error(r, 2) and "40x24" in r.output
    monkeypatch.setattr(pipeline, "read_frame", real)
    # in a batch it fails that frame (exit 3), before the kernels
    r = run(["batch", src, "-o", tmp_path / "out", "--focus-pixel", "400,3", "--no-ao"])
    assert r.exit_code == 3 and "--focus-pixel" in r.output


@pytest.mark.skipif(os.geteuid() == 0, reason="root can read a mode-000 file")
def test_an_unreadable_input_exits_1(tmp_path):
    src = frame(tmp_path / "in.exr")
    src.chmod(0)
    r = run(["apply", src, "-o", tmp_path / "o.exr", *FAST_ARGS])
    assert "permission denied" in one_line_error(r, 1)


def test_a_stopped_batch_keeps_its_temporary_and_finishes(tmp_path):
    """The reported sequence with real processes: batch A is stopped (SIGSTOP) while it writes
    a frame; batch B runs the same frames meanwhile. B must leave A's temporary alone, and A,
    continued, finishes without dying (its frame appeared meanwhile: kept, not replaced)."""
    import signal
    import sys

    src = tmp_path / "in"
    src.mkdir()
    for k in (1, 2):
        frame(src / f"s.{k:04d}.exr", 1024, 768, seed=k)
    out = tmp_path / "out"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "ssaopost_cli.main", "batch", str(src), "-o", str(out), "-j", "1",
           "-q", *FAST_ARGS]
    a = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        temp = None
        while time.monotonic() < deadline and a.poll() is None and temp is None:
            names = [n for n in (os.listdir(out) if out.is_dir() else []) if n.endswith(".tmp.exr")]
            temp = out / names[0] if names else None
            time.sleep(0.001)
        if temp is None:
            pytest.skip("batch A finished before it could be stopped")
        a.send_signal(signal.SIGSTOP)
        time.sleep(1.1)    # B starts after A's last write (the old rule: an old temporary is stale)
        r = run(["batch", src, "-o", out, "-j", "1", *FAST_ARGS])
        assert r.exit_code == 0, r.output
        assert temp.exists()
    finally:
        a.send_signal(signal.SIGCONT)
        _out, err = a.communicate(timeout=120)
    assert a.returncode == 0, err
    assert visible(out) == ["s.0001.exr", "s.0002.exr"] and hidden(out) == []
    for name in visible(out):
        assert exr._read_back(str(out / name)) is None
