"""EXR I/O: round trips, per-channel types, parts, windows, atomic writes."""

import os

import numpy as np
import pytest

from ssaopost.errors import InputError, OutputExistsError
from ssaopost.io.exr import ExrPart, read_exr, write_channels, write_exr


def test_single_channel_round_trip_is_exact(tmp_path):
    # OpenImageIO 3.2 writes garbage from 2-D buffers; write_channels always sends (H, W, C).
    a = np.random.default_rng(0).uniform(-5, 5, (7, 11)).astype(np.float32)
    write_channels(tmp_path / "y.exr", {"Y": a})
    part = read_exr(tmp_path / "y.exr").parts[0]
    assert part.channel_names == ("Y",)
    np.testing.assert_array_equal(part.channel("Y"), a)


def test_per_channel_formats_and_attributes_survive(tmp_path):
    rng = np.random.default_rng(1)
    ch = {"R": rng.random((4, 5)), "G": rng.random((4, 5)), "Z": rng.random((4, 5)) * 100}
    write_channels(tmp_path / "a.exr", ch, formats={"R": "half", "G": "half"},
                   attributes={"my:thing": "hello", "my:num": 2.5})
    img = read_exr(tmp_path / "a.exr")
    p = img.parts[0]
    assert p.channel_formats == ("half", "half", "float")
    assert p.attribute("my:thing") == "hello" and p.attribute("my:num") == 2.5
    write_exr(tmp_path / "b.exr", img.parts)
    q = read_exr(tmp_path / "b.exr").parts[0]
    assert q.channel_formats == p.channel_formats
    np.testing.assert_array_equal(q.pixels, p.pixels)


def test_multipart_and_data_windows_round_trip(tmp_path):
    a = ExrPart("beauty", np.ones((4, 6, 3), np.float32), ("R", "G", "B"), ("half",) * 3,
                x=2, y=1, full_width=10, full_height=8)
    b = ExrPart("depth", np.full((8, 10, 1), 3.0, np.float32), ("Z",), ("float",),
                x=0, y=0, full_width=10, full_height=8)
    write_exr(tmp_path / "m.exr", [a, b])
    img = read_exr(tmp_path / "m.exr")
    assert [p.name for p in img.parts] == ["beauty", "depth"]
    assert (img.parts[0].x, img.parts[0].y, img.parts[0].width) == (2, 1, 6)
    assert img.parts[1].channel_formats == ("float",)


def test_refuses_existing_and_leaves_no_temporary(tmp_path):
    write_channels(tmp_path / "y.exr", {"Y": np.zeros((2, 2))})
    with pytest.raises(OutputExistsError):
        write_channels(tmp_path / "y.exr", {"Y": np.zeros((2, 2))}, overwrite=False)
    assert sorted(os.listdir(tmp_path)) == ["y.exr"]


def test_the_temporary_is_reserved_and_locked_and_outputs_get_umask_permissions(tmp_path):
    # The writer gets mkstemp's file, locked while it is written (batch tells a live writer's
    # temporary from an abandoned one by the lock, not by its age).
    from ssaopost.frames.batch import _TEMP_NAME
    from ssaopost.io.exr import atomic_path, temp_in_use

    umask = os.umask(0)
    os.umask(umask)
    with atomic_path(tmp_path / "shot.0001.exr", overwrite=False) as tmp:
        st = os.lstat(tmp)
        assert not os.path.islink(tmp) and st.st_size == 0
        assert st.st_mode & 0o777 == 0o666 & ~umask
        assert os.path.dirname(tmp) == str(tmp_path)
        assert _TEMP_NAME.match(os.path.basename(tmp))   # batch still recognises stale ones
        assert temp_in_use(tmp)
        with open(tmp, "wb") as f:
            f.write(b"x")
    assert sorted(os.listdir(tmp_path)) == ["shot.0001.exr"]
    write_channels(tmp_path / "y.exr", {"Y": np.zeros((2, 2))})
    assert os.stat(tmp_path / "y.exr").st_mode & 0o777 == 0o666 & ~umask


def test_in_a_shared_sticky_folder_the_temporary_stays_reserved(tmp_path):
    # In /tmp-like folders others may create names but not replace our file: the writer gets
    # mkstemp's file itself, so nobody can put a link under the temporary's name meanwhile.
    from ssaopost.io.exr import atomic_path

    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    umask = os.umask(0)
    os.umask(umask)
    with atomic_path(shared / "a.exr", overwrite=False) as tmp:
        st = os.lstat(tmp)
        assert not os.path.islink(tmp) and st.st_size == 0
        assert st.st_mode & 0o777 == 0o666 & ~umask
    write_channels(shared / "y.exr", {"Y": np.zeros((2, 2))})
    assert os.stat(shared / "y.exr").st_mode & 0o777 == 0o666 & ~umask
    assert sorted(os.listdir(shared)) == ["a.exr", "y.exr"]


@pytest.mark.parametrize("content", [b"", b"hello world, not an exr", b"\x76\x2f\x31\x01garbage"])
def test_bad_files_are_input_errors(tmp_path, content):
    p = tmp_path / "bad.exr"
    p.write_bytes(content)
    with pytest.raises(InputError) as err:
        read_exr(p)
    assert str(p) in str(err.value) and "\n" not in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_exr(tmp_path / "nope.exr")


@pytest.mark.parametrize("tiled_first", [True, False])
def test_parts_mixing_tiles_and_scanlines_are_written_as_scanlines(tmp_path, tiled_first):
    """OpenImageIO cannot write such a file (a crash with the tiled part first, an error with
    it second): the parts go out as scanlines, same pixels, with a warning."""
    from ssaopost.errors import SsaoPostWarning

    a = np.arange(40 * 20 * 2, dtype=np.float32).reshape(40, 20, 2)
    tiled = ExrPart("t", a, ("R", "G"), ("float", "float"), tile_width=16, tile_height=16)
    flat = ExrPart("s", a + 1, ("Z", "V"), ("half", "float"))
    parts = [tiled, flat] if tiled_first else [flat, tiled]
    with pytest.warns(SsaoPostWarning, match="mix tiled and scanline"):
        write_exr(tmp_path / "mixed.exr", parts)
    back = read_exr(tmp_path / "mixed.exr")
    assert [p.name for p in back.parts] == [p.name for p in parts]
    assert all(p.tile_width == 0 for p in back.parts)
    for got, want in zip(back.parts, parts):
        np.testing.assert_array_equal(got.pixels, want.pixels)
    assert tiled.tile_width == 16              # the caller's parts are not modified


def test_a_png_cut_short_is_an_error_and_not_published(tmp_path, monkeypatch):
    # OpenImageIO's PNG writer reports success when the disk fills mid-file: the file's end is
    # checked instead (a real full disk needs a tiny mount, so the cut is simulated here).
    from ssaopost.errors import OutputError
    from ssaopost.io import exr

    rgb = np.random.default_rng(3).random((9, 13, 3)).astype(np.float32)
    exr.write_png(tmp_path / "ok.png", rgb)
    assert exr.png_complete(tmp_path / "ok.png")
    data = (tmp_path / "ok.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[:-5])
    assert not exr.png_complete(tmp_path / "cut.png")
    assert not exr.png_complete(tmp_path / "missing.png")

    real_close = exr.oiio.ImageOutput.close

    def close_and_lose_the_tail(self):
        ok = real_close(self)
        name = [n for n in os.listdir(tmp_path) if n.endswith(".tmp.png")][0]
        with open(tmp_path / name, "r+b") as fh:
            fh.truncate(len(data) // 2)
        return ok
    monkeypatch.setattr(exr.oiio.ImageOutput, "close", close_and_lose_the_tail)
    with pytest.raises(OutputError) as err:
        exr.write_png(tmp_path / "full.png", rgb)
    assert "disk full" in str(err.value) and "\n" not in str(err.value)
    assert sorted(os.listdir(tmp_path)) == ["cut.png", "ok.png"]


def test_an_empty_temporary_of_a_killed_writer_is_stale_at_once(tmp_path):
    # A writer killed after its EXR writer truncated the temporary but before any data (small
    # frames are written at close) leaves a young, empty file: a rerun a moment later must
    # remove it, since only a live writer's lock, never age or size, marks one in use.
    import subprocess
    import sys
    import time

    from ssaopost.frames.batch import _remove_stale
    from ssaopost.io.exr import temp_in_use

    code = ("import os, sys; from ssaopost.io.exr import atomic_path\n"
            "with atomic_path(sys.argv[1], overwrite=False) as tmp:\n"
            "    open(tmp, 'wb').close(); print(tmp, flush=True); os._exit(9)\n")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "shot.0001.exr")],
                       capture_output=True, text=True)
    assert r.returncode == 9, r.stderr
    tmp = r.stdout.strip()
    assert os.path.exists(tmp) and os.path.getsize(tmp) == 0
    assert not temp_in_use(tmp)
    assert _remove_stale([tmp], time.time() + 1.0) == [tmp]
    assert os.listdir(tmp_path) == []      # nothing else was left (no unlocked-name file)
