"""Scanline parts are read and written in row bands (issue 9: peak memory, write threads).
A banded read must equal a whole-part read, and a banded write the file of one write_image
call, for any band size, with offset data windows, mixed half/float channels and several
parts."""

import numpy as np
import OpenImageIO as oiio
import pytest

from ssaopost.io import exr
from ssaopost.io.exr import ExrPart, read_exr, write_exr


def _whole_read(path):
    """Reference: OIIO's read_image of every part (all channels as float)."""
    inp = oiio.ImageInput.open(str(path))
    out = []
    sub = 0
    while inp.seek_subimage(sub, 0):
        spec = inp.spec()
        out.append(np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, "float"))
                   .reshape(spec.height, spec.width, spec.nchannels))
        sub += 1
    inp.close()
    return out


def _two_parts(seed, h, w, compression, line_order=None):
    """A half/float part with offset windows, NaN and inf, and a float part beside it."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(h, w, 3)).astype(np.float32)
    a[3, 4, 0] = np.inf
    a[h - 7, 6, 1] = np.nan
    b = rng.normal(size=(h - 6, w, 2)).astype(np.float32)
    # a fixed capture date: OpenImageIO stamps the time of writing otherwise (seconds apart)
    attrs = [("compression", "string", compression), ("DateTime", "string", "2026:01:02 03:04:05")]
    if line_order:
        attrs.append(("openexr:lineOrder", "string", line_order))
    return [ExrPart("beauty", a, ("R", "G", "B"), ("half", "half", "float"), x=-3, y=-5,
                    full_width=w, full_height=h - 10, attributes=list(attrs)),
            ExrPart("aux", b, ("Z", "V"), ("float", "float"), x=2, y=7,
                    full_width=w, full_height=h - 10, attributes=list(attrs))]


@pytest.mark.parametrize("compression", ["zips", "piz"])   # 1-row and 32-row chunks
@pytest.mark.parametrize("band", [1, 7, 16, 33, 1000])
def test_banded_read_equals_whole_read(tmp_path, monkeypatch, band, compression):
    path = tmp_path / "mixed.exr"
    write_exr(path, _two_parts(3, 45, 38, compression), overwrite=True)
    monkeypatch.setattr(exr, "READ_BAND_ROWS", band)
    img = read_exr(path)
    ref = _whole_read(path)
    inp = oiio.ImageInput.open(str(path))
    assert inp.spec().getattribute("compression") == compression
    inp.close()
    assert len(img.parts) == 2
    for part, want in zip(img.parts, ref):
        assert part.pixels.dtype == np.float32 and part.pixels.flags.c_contiguous
        np.testing.assert_array_equal(part.pixels, want)
    assert (img.parts[0].x, img.parts[0].y, img.parts[1].x, img.parts[1].y) == (-3, -5, 2, 7)



def _recording_second_reader(monkeypatch):
    calls = []
    real = exr._second_reader

    def record(path, sub, spec, identity):
        calls.append(sub)
        return real(path, sub, spec, identity)
    monkeypatch.setattr(exr, "_second_reader", record)
    return calls


def test_two_readers_split_the_bands_and_one_io_thread_keeps_one(tmp_path, monkeypatch):
    path = tmp_path / "mixed.exr"
    write_exr(path, _two_parts(5, 45, 38, "zips"), overwrite=True)
    monkeypatch.setattr(exr, "READ_BAND_ROWS", 4)    # 12 and 10 bands
    monkeypatch.setattr(exr, "get_io_threads", lambda: 2)
    calls = _recording_second_reader(monkeypatch)
    ref = _whole_read(path)
    img = read_exr(path)
    assert calls == [0, 1]                           # each part read by two readers
    for part, want in zip(img.parts, ref):
        np.testing.assert_array_equal(part.pixels, want)
    calls.clear()
    monkeypatch.setattr(exr, "get_io_threads", lambda: 1)    # --threads 1, batch workers
    img = read_exr(path)
    assert calls == []
    for part, want in zip(img.parts, ref):
        np.testing.assert_array_equal(part.pixels, want)



@pytest.mark.parametrize("replacement", ["another_frame", "not_an_exr"])
def test_a_file_renamed_in_during_the_read_is_not_mixed_in(tmp_path, monkeypatch, replacement):
    # a renderer writing frames atomically may rename a new file over the one being read:
    # the second reader must not read it (one reader reads every band of the file opened)
    path = tmp_path / "frame.exr"
    write_exr(path, _two_parts(5, 45, 38, "zips"), overwrite=True)
    ref = _whole_read(path)
    other = tmp_path / "other.exr"
    if replacement == "another_frame":
        write_exr(other, _two_parts(6, 45, 38, "zips"), overwrite=True)
    else:
        other.write_bytes(b"not an EXR at all")
    monkeypatch.setattr(exr, "READ_BAND_ROWS", 4)
    monkeypatch.setattr(exr, "get_io_threads", lambda: 2)
    real_two = exr._two_readers

    def rename_in(n_bands):
        if other.exists():
            other.replace(path)
        return real_two(n_bands)
    monkeypatch.setattr(exr, "_two_readers", rename_in)
    calls = _recording_second_reader(monkeypatch)
    oiio.geterror()
    img = exr.read_exr(path)
    assert calls == [0, 1]
    for part, want in zip(img.parts, ref):
        np.testing.assert_array_equal(part.pixels, want)
    assert oiio.geterror() == ""    # no error left pending (OpenImageIO prints those at exit)

def test_damage_in_the_second_readers_half_is_one_clear_error(tmp_path, monkeypatch):
    rng = np.random.default_rng(9)
    part = ExrPart(None, rng.normal(size=(64, 40, 3)).astype(np.float32), ("R", "G", "B"),
                   ("float",) * 3, attributes=[("compression", "string", "zips")])
    path = tmp_path / "cut.exr"
    write_exr(path, [part], overwrite=True)
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * 0.8)])    # the last rows' chunks are missing
    monkeypatch.setattr(exr, "READ_BAND_ROWS", 4)
    monkeypatch.setattr(exr, "get_io_threads", lambda: 2)
    calls = _recording_second_reader(monkeypatch)
    with pytest.raises(exr.InputError) as err:
        read_exr(path)
    assert calls == [0]
    msg = str(err.value)
    assert str(path) in msg and "\n" not in msg and exr.DAMAGED_HINT.strip() in msg

def test_band_rows_bounded_by_bytes_in_whole_chunks():
    assert exr._band_rows(1920, 10, "zip") == 208           # 16 MiB / (1920 px x 10 ch x 4 B)
    assert exr._band_rows(3840, 10, "zip") == 96
    assert exr._band_rows(3840, 10, "piz") == 96
    assert exr._band_rows(64, 4, "zip") == exr.READ_BAND_ROWS  # narrow: the row limit
    assert exr._band_rows(10 ** 7, 10, "zip") == 16           # never under one chunk
    assert exr._band_rows(3840, 10, "dwab") == 256            # DWAB: 256-row chunks
    assert exr._band_rows(3840, 10, "htj2k256") == 256
    assert exr._band_rows(3840, 10, "dwaa:45") == 96
    for w, c in ((1920, 10), (3840, 10), (7680, 10)):
        for comp in ("zip", "piz", "zips", "none", None):
            rows = exr._band_rows(w, c, comp)
            assert rows * w * c * 4 <= exr.READ_BAND_BYTES
            assert rows % exr.CHUNK_ROWS.get(comp or "piz", 32) == 0


@pytest.mark.parametrize("line_order", [None, "increasingY", "decreasingY"])
@pytest.mark.parametrize("compression", ["zips", "zip", "piz"])   # 1-, 16- and 32-row chunks
@pytest.mark.parametrize("band", [1, 16, 40])
def test_banded_write_equals_one_call_write(tmp_path, monkeypatch, band, compression, line_order):
    """Scanline parts are written in row bands: the file must be byte for byte the one
    OpenImageIO's write_image makes (offset data windows, half and float, two parts, either
    line order), and read back as written."""
    h, w = 77, 29
    parts = _two_parts(5, h, w, compression, line_order)
    monkeypatch.setattr(exr, "READ_BAND_ROWS", 10 ** 6)    # whole parts: one write_image each
    write_exr(tmp_path / "whole.exr", parts)
    monkeypatch.setattr(exr, "READ_BAND_ROWS", band)
    assert exr._band_rows(w, 3, compression) < h              # the banded path is taken
    write_exr(tmp_path / "banded.exr", parts)
    assert (tmp_path / "banded.exr").read_bytes() == (tmp_path / "whole.exr").read_bytes()
    back = read_exr(tmp_path / "banded.exr")
    np.testing.assert_array_equal(back.parts[1].pixels, parts[1].pixels)
    np.testing.assert_array_equal(back.parts[0].pixels[..., 2], parts[0].pixels[..., 2])
    half = parts[0].pixels[..., :2].astype(np.float16).astype(np.float32)
    np.testing.assert_array_equal(back.parts[0].pixels[..., :2], half)
    assert back.parts[0].attribute("openexr:lineOrder") == (line_order or "increasingY")
    assert (back.parts[0].x, back.parts[0].y, back.parts[1].x, back.parts[1].y) == (-3, -5, 2, 7)
