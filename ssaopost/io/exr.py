"""EXR input and output. The only module that imports OpenImageIO.

A file is read into an :class:`ExrImage`: one :class:`ExrPart` per subimage (part), each with
its windows, channel names, per-channel pixel types, header attributes and pixels as a float32
array of shape (H, W, C) (``uint`` channels are kept as exact float64-free uint32 copies in
``uint_channels``). Writing takes parts of the same form, keeps every window and attribute,
and is atomic: a locked temporary file in the destination folder, fsync'ed and checked
complete, then a rename that never replaces an existing file unless asked to (see
:func:`atomic_path`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import functools
import os
import stat
import struct
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from ..errors import InputError, OutputError, OutputExistsError, SsaoPostWarning

#: Rows per read of a scanline part (a multiple of ZIP's 16-row and PIZ's 32-row chunks): the
#: read buffer is a band, not a second copy of the frame (at 8K with 10 channels, 1.2 GiB).
READ_BAND_ROWS = 256
#: ... and at most this many bytes per band: OpenImageIO returns each band in a fresh buffer,
#: and glibc serves blocks over 32 MiB with a new mapping every time (each page faulted in
#: again: a 4K frame's read spent 0.3-1.1 s of system time on 86k faults with 39 MB bands).
#: Smaller bands reuse the same heap block.
READ_BAND_BYTES = 16 << 20


#: A scanline part of at least this many bands is read by two readers at once (two ImageInputs
#: on the file, one per half of the bands) when OpenImageIO may use two or more threads. One
#: reader leaves the decoding threads idle at the end of every band (its last chunks) and while
#: the band is copied into the part; two keep them busy. Measured (the
#: perf frames, 10 float channels, ZIP, 2 threads, medians of 7-9 interleaved rounds): 3840x2160
#: 0.422 -> 0.394 s, 1920x1080 0.105 -> 0.094 s, for 5 % more CPU time at 4K.
TWO_READERS_MIN_BANDS = 4

#: Scanlines per compressed chunk of each EXR compression (OpenEXR's table); a band that splits
#: a chunk would make OpenImageIO decode that chunk once per band.
#: (DWAB's and HTJ2K-256's 256 rows make wide frames' bands larger than READ_BAND_BYTES: one
#: chunk per band is the minimum, and decoding a chunk twice would cost more than the faults.)
CHUNK_ROWS = {"none": 1, "rle": 1, "zips": 1, "zip": 16, "pxr24": 16, "piz": 32, "b44": 32,
              "b44a": 32, "dwaa": 32, "dwab": 256, "htj2k32": 32, "htj2k256": 256}


def _band_rows(width: int, nchannels: int, compression: str | None = None) -> int:
    """Rows per banded read: READ_BAND_ROWS, fewer for wide frames (READ_BAND_BYTES), always
    whole chunks of the file's compression (at least one chunk)."""
    name = (compression or "").split(":")[0].lower()
    chunk = CHUNK_ROWS.get(name, 32)
    fit = READ_BAND_BYTES // max(1, width * nchannels * 4)
    rows = min(READ_BAND_ROWS, fit)
    return max(chunk, rows // chunk * chunk)

# Attributes that describe the file layout rather than the image; OIIO recomputes them. The MIP
# level attributes too (OpenImageIO writes MIP levels for a "Plain Texture" textureformat):
# only level 0 is read, and a header declaring levels that are not written makes a file whose
# levels 1.. cannot be read (a texture input's output).
_LAYOUT_ATTRIBUTES = {"oiio:subimages", "openexr:chunkCount", "oiio:subimagename",
                      "oiio:miplevels", "openexr:levelmode", "openexr:roundingmode",
                      "textureformat"}


@dataclass
class ExrPart:
    """One part (subimage) of an EXR file. ``pixels[y, x, c]`` covers the data window."""

    name: str | None
    pixels: np.ndarray                     # (H, W, C) float32 for half/float channels
    channel_names: tuple[str, ...]
    channel_formats: tuple[str, ...]       # 'half', 'float' or 'uint' per channel
    x: int = 0
    y: int = 0
    full_x: int = 0
    full_y: int = 0
    full_width: int = 0
    full_height: int = 0
    tile_width: int = 0
    tile_height: int = 0
    attributes: list = field(default_factory=list)   # [(name, type string, value)]
    uint_channels: dict = field(default_factory=dict)  # name -> (H, W) uint32, exact

    @property
    def width(self) -> int:
        return self.pixels.shape[1]

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    def attribute(self, name, default=None):
        for n, _t, v in self.attributes:
            if n == name:
                return v
        return default

    def channel(self, name: str) -> np.ndarray:
        return self.pixels[:, :, self.channel_names.index(name)]


@dataclass
class ExrImage:
    path: str
    parts: list[ExrPart]

    def channels(self):
        """Every (part index, channel name) in file order."""
        return [(k, n) for k, p in enumerate(self.parts) for n in p.channel_names]


def _oiio_error(obj=None) -> str:
    """OpenImageIO's pending error text as one line (it can hold undecodable bytes)."""
    msg = ""
    for source in (obj, oiio):
        if source is None or msg:
            continue
        try:
            msg = source.geterror()
        except (UnicodeDecodeError, RuntimeError, AttributeError):
            msg = "the error text is not readable (corrupt header?)"
    msg = " ".join(str(msg).split())
    if len(msg) > 300:
        msg = msg[:300] + "..."
    return msg or "unknown OpenImageIO error"


#: The fix for a file OpenImageIO cannot decode, appended to those errors.
DAMAGED_HINT = " (the file is damaged or truncated: render or copy it again)"

# What OpenImageIO's bindings raise on damaged data, instead of returning None.
_OIIO_READ_ERRORS = (RuntimeError, ValueError, UnicodeDecodeError, OverflowError, TypeError)


def _format_name(t) -> str:
    s = str(t)
    return {"half": "half", "float": "float", "uint": "uint", "uint32": "uint"}.get(s, s)


def read_exr(path) -> ExrImage:
    """Read every part of an EXR file. Raises :class:`InputError` with a one-line reason."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(path, "no such file; check the path")
    if os.path.isdir(path):
        raise InputError(path, "is a directory, not an EXR file")
    if not os.access(path, os.R_OK):
        raise InputError(path, "permission denied; make the file readable")
    try:   # non-blocking: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise InputError(path, f"cannot open: {exc.strerror}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise InputError(path, f"is {file_kind(mode)}, not a regular file; give an EXR file")
        magic = os.pread(fd, 4, 0)
    finally:
        os.close(fd)
    if magic != b"\x76\x2f\x31\x01":
        raise InputError(path, "not an OpenEXR file (bad magic number)")
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(shown_path(path), "the name is not valid UTF-8, which OpenImageIO "
                         "cannot open; rename the file") from None
    identity = _file_identity(path)    # the file the first reader opens (see _second_reader)
    return _each_part(path, lambda inp, sub: _read_part(inp, path, sub, identity))


def _each_part(path: str, read_one) -> ExrImage:
    """Open ``path`` and collect ``read_one(inp, sub)`` for every part, with the one-line
    errors of a file that cannot be opened, is damaged or has no parts."""
    try:
        inp = oiio.ImageInput.open(path)
    except _OIIO_READ_ERRORS as exc:
        raise InputError(path, f"cannot open EXR: {' '.join(str(exc).split())[:300]}"
                         f"{DAMAGED_HINT}") from None
    if inp is None:
        raise InputError(path, f"cannot open EXR: {_oiio_error()}{DAMAGED_HINT}")
    try:
        parts = []
        sub = 0
        while inp.seek_subimage(sub, 0):
            parts.append(read_one(inp, sub))
            sub += 1
    except _OIIO_READ_ERRORS as exc:
        raise InputError(path, f"damaged EXR: {' '.join(str(exc).split())[:300]}{DAMAGED_HINT}") from None
    finally:
        inp.close()
    if not parts:
        raise InputError(path, "the file has no image parts")
    return ExrImage(path, parts)


def read_header(path) -> ExrImage:
    """The parts of an EXR file without their pixels (``pixels`` is a zero-copy read-only
    array of the part's shape): windows, channels and attributes for checks before the read.
    Raises :class:`InputError` like :func:`read_exr`."""
    path = os.fspath(path)
    try:
        path.encode("utf-8")
        regular = os.path.isfile(path)
    except UnicodeEncodeError:
        regular = False
    if not regular:
        return read_exr(path)   # its one-line error (missing, a folder, a FIFO, the name...)
    return _each_part(path, _header_part)


def _header_part(inp, sub) -> ExrPart:
    """One part's spec as an :class:`ExrPart` whose pixels are a zero-copy placeholder."""
    spec = inp.spec()
    formats = (tuple(_format_name(t) for t in spec.channelformats) if spec.channelformats
               else (_format_name(spec.format),) * spec.nchannels)
    name = spec.getattribute("name")
    return ExrPart(
        name=name if isinstance(name, str) else None,
        pixels=np.broadcast_to(np.float32(0), (spec.height, spec.width, spec.nchannels)),
        channel_names=tuple(spec.channelnames), channel_formats=formats, x=spec.x,
        y=spec.y, full_x=spec.full_x, full_y=spec.full_y, full_width=spec.full_width,
        full_height=spec.full_height, tile_width=spec.tile_width,
        tile_height=spec.tile_height,
        attributes=[(a.name, str(a.type), a.value) for a in spec.extra_attribs
                    if a.name not in _LAYOUT_ATTRIBUTES])


def _read_part(inp, path, sub, identity=None) -> ExrPart:
    spec = inp.spec()
    if spec.deep:
        raise InputError(path, f"part {sub} is a deep image; flatten it (e.g. oiiotool --flatten) first")
    if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
        raise InputError(path, f"part {sub} is empty ({spec.width}x{spec.height}, {spec.nchannels} channels)")
    names = tuple(spec.channelnames)
    if spec.channelformats:
        formats = tuple(_format_name(t) for t in spec.channelformats)
    else:
        formats = (_format_name(spec.format),) * spec.nchannels
    pixels = None   # allocated below unless the whole part is one float read
    uints = {}
    c = 0
    while c < spec.nchannels:  # read runs of channels of one type natively
        e = c
        while e < spec.nchannels and (formats[e] == "uint") == (formats[c] == "uint"):
            e += 1
        band_rows = _band_rows(spec.width, e - c, spec.getattribute("compression"))
        if formats[c] != "uint" and not spec.tile_width and spec.height > band_rows:
            # scanline file: read in row bands straight into the part (OIIO's read_image
            # holds its own frame-sized buffer besides the array it returns)
            if pixels is None:
                pixels = np.empty((spec.height, spec.width, spec.nchannels), np.float32)
            starts = list(range(0, spec.height, band_rows))
            second = (_second_reader(path, sub, spec, identity)
                      if identity is not None and _two_readers(len(starts)) else None)
            if second is None:
                _read_bands(inp, path, sub, spec, c, e, band_rows, starts, pixels)
            else:
                with contextlib.closing(second):
                    _read_halves(inp, second, path, sub, spec, c, e, band_rows, starts, pixels)
            c = e
            continue
        if formats[c] == "uint":
            data = inp.read_image(sub, 0, c, e, "uint")
        else:
            data = inp.read_image(sub, 0, c, e, "float")
        if data is None or not isinstance(data, np.ndarray):
            raise InputError(path, f"cannot read pixels of part {sub}: {_oiio_error(inp)}{DAMAGED_HINT}")
        data = data.reshape(spec.height, spec.width, e - c)
        if c == 0 and e == spec.nchannels and formats[c] != "uint" \
                and data.dtype == np.float32 and data.flags.c_contiguous and data.flags.writeable:
            pixels = data   # one run of float channels: OIIO's array is the part (no copy)
            c = e
            continue
        if pixels is None:
            pixels = np.empty((spec.height, spec.width, spec.nchannels), np.float32)
        if formats[c] == "uint":
            for k in range(c, e):
                uints[names[k]] = np.ascontiguousarray(data[:, :, k - c])
            pixels[:, :, c:e] = data.astype(np.float32)
        else:
            pixels[:, :, c:e] = data
        del data   # before the next run is read
        c = e
    attrs = [(a.name, str(a.type), a.value) for a in spec.extra_attribs
             if a.name not in _LAYOUT_ATTRIBUTES]
    name = spec.getattribute("name")
    return ExrPart(
        name=name if isinstance(name, str) else None, pixels=pixels, channel_names=names,
        channel_formats=formats, x=spec.x, y=spec.y, full_x=spec.full_x, full_y=spec.full_y,
        full_width=spec.full_width, full_height=spec.full_height, tile_width=spec.tile_width,
        tile_height=spec.tile_height, attributes=attrs, uint_channels=uints)


def _read_bands(inp, path, sub, spec, c, e, band_rows, starts, pixels):
    """Read channels c..e of the bands of ``band_rows`` rows starting at ``starts`` into
    ``pixels``."""
    for y0 in starts:
        y1 = min(spec.height, y0 + band_rows)
        band = inp.read_scanlines(sub, 0, spec.y + y0, spec.y + y1, 0, c, e, "float")
        if band is None or not isinstance(band, np.ndarray):
            raise InputError(path, f"cannot read pixels of part {sub}: {_oiio_error(inp)}{DAMAGED_HINT}")
        pixels[y0:y1, :, c:e] = band.reshape(y1 - y0, spec.width, e - c)


def _read_halves(inp, inp2, path, sub, spec, c, e, band_rows, starts, pixels):
    """The first half of the bands by ``inp`` on this thread, the second by ``inp2`` on a
    worker thread (one reader reads them all if no thread can be started)."""
    half = len(starts) // 2
    try:
        ex = ThreadPoolExecutor(1, thread_name_prefix="ssaopost-read")
        lower = ex.submit(_read_bands, inp2, path, sub, spec, c, e, band_rows, starts[half:],
                          pixels)
    except RuntimeError:     # no thread to be had (interpreter shutting down, thread limit)
        _read_bands(inp, path, sub, spec, c, e, band_rows, starts, pixels)
        return
    with ex:
        try:
            _read_bands(inp, path, sub, spec, c, e, band_rows, starts[:half], pixels)
        finally:
            lower.result()   # waits; the second reader's error is raised here


def _file_identity(path):
    """What tells one file at ``path`` from another put in its place, or None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _two_readers(n_bands: int) -> bool:
    """Whether a part of ``n_bands`` bands is read by two readers (TWO_READERS_MIN_BANDS)."""
    return n_bands >= TWO_READERS_MIN_BANDS and (get_io_threads() or os.cpu_count() or 1) >= 2


def _second_reader(path, sub, spec, identity):
    """A second ImageInput at part ``sub`` of the same file (``identity``, taken before the first
    reader opened it: a file renamed into its place meanwhile is not read) with the same
    layout, or None: then one reader reads every band. Leaves no OpenImageIO error pending
    (OpenImageIO prints those at exit)."""
    try:
        inp = oiio.ImageInput.open(path)
    except _OIIO_READ_ERRORS:
        oiio.geterror()
        return None
    if inp is None:
        oiio.geterror()
        return None
    try:
        s2 = inp.spec() if inp.seek_subimage(sub, 0) else None
        same = (s2 is not None and _file_identity(path) == identity
                and (s2.width, s2.height, s2.nchannels, s2.y) == (spec.width, spec.height,
                                                                  spec.nchannels, spec.y))
    except _OIIO_READ_ERRORS:
        same = False
    if not same:
        inp.geterror()
        inp.close()
        oiio.geterror()
        return None
    return inp


def _spec_for(part: ExrPart):
    h, w, nc = part.pixels.shape
    uniform = len(set(part.channel_formats)) == 1
    spec = oiio.ImageSpec(w, h, nc, part.channel_formats[0] if uniform else "float")
    spec.x, spec.y = part.x, part.y
    spec.full_x, spec.full_y = part.full_x, part.full_y
    spec.full_width = part.full_width or w
    spec.full_height = part.full_height or h
    spec.tile_width, spec.tile_height = part.tile_width, part.tile_height
    spec.channelnames = tuple(part.channel_names)
    if not uniform:  # per-channel types; a uniform part is described by spec.format alone
        spec.channelformats = tuple(oiio.TypeDesc(f) for f in part.channel_formats)
    for name, typ, value in part.attributes:
        if name in _LAYOUT_ATTRIBUTES or name == "name":
            continue
        try:
            spec.attribute(name, oiio.TypeDesc(typ), value)
        except Exception:  # an attribute type OIIO cannot round-trip from Python; skip it
            continue
    if part.name:
        spec.attribute("name", part.name)
    if spec.getattribute("compression") is None:
        spec.attribute("compression", "zip")
    return spec


def _write_pixels(out, part: ExrPart, spec):
    if "uint" in part.channel_formats:
        if not all(f == "uint" for f in part.channel_formats):
            raise OutputError(out.geterror() or "output",
                              "cannot write a part that mixes uint and float channels")
        data = np.stack([part.uint_channels[n] for n in part.channel_names], axis=-1)
        return out.write_image(np.ascontiguousarray(data, dtype=np.uint32))
    # Note: OpenImageIO 3.2 writes garbage from a 2-D buffer; always pass (H, W, C).
    pixels = np.ascontiguousarray(part.pixels, dtype=np.float32)
    h, w, nc = pixels.shape
    band_rows = _band_rows(w, nc, spec.getattribute("compression"))
    line_order = spec.getattribute("openexr:lineOrder") or "increasingY"
    if part.tile_width or h <= band_rows or line_order != "increasingY":
        # (a decreasingY file written in top-down bands came out garbled where it had half
        # channels; write_image orders its rows itself)
        return out.write_image(pixels)
    # A scanline part goes in the read's bands (whole compression chunks), one write_scanlines
    # each: faster on two threads than one write_image call, which OpenImageIO passes on to
    # OpenEXR in pieces of about 16 MB, at 4K not whole ZIP chunks (OpenEXR's two compression
    # threads were about 80 % busy). 3840x2160, 10 float channels, ZIP: 1.22-1.34 s in one
    # call, 1.05-1.17 s in bands of 96-192 rows; 1.85-2.03 s on one thread either way
    # (5-9 interleaved rounds; 1920x1080: 0.31 -> 0.28 s).
    for y0 in range(0, h, band_rows):
        y1 = min(h, y0 + band_rows)
        if not out.write_scanlines(part.y + y0, part.y + y1, 0, pixels[y0:y1]):
            return False
    return True


def check_output_folder(path) -> str:
    """The folder ``path`` would be written into; raises :class:`OutputError` if it is missing
    or not writable."""
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    if not os.path.isdir(folder):
        raise OutputError(path, f"output folder {folder} does not exist; create it first")
    if not os.access(folder, os.W_OK):
        raise OutputError(path, f"output folder {folder} is not writable")
    return folder


def file_kind(mode: int) -> str:
    """What a non-regular file is, for messages ('a directory', 'a FIFO', ...)."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link")):
        if test(mode):
            return name
    return "a regular file" if stat.S_ISREG(mode) else "not a regular file"


def shown_path(path) -> str:
    """``path`` printable: bytes that are not UTF-8 shown as \\xNN escapes."""
    return os.fsencode(os.fspath(path)).decode("utf-8", "backslashreplace")


def check_output_target(path, overwrite: bool) -> None:
    """Refuse an output name OpenImageIO cannot open (not UTF-8), anything but a regular file
    (a directory, FIFO, device, socket or symbolic link: ``--overwrite`` replaces regular
    files only) and an existing file without ``overwrite``. Raises :class:`OutputError`."""
    path = os.fspath(path)
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        raise OutputError(shown_path(path), "the name is not valid UTF-8, which OpenImageIO "
                          "cannot write; choose a UTF-8 name") from None
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return    # (the folder checks say what is wrong with the folder)
    except OSError as exc:
        raise OutputError(path, f"cannot check the output: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(path, f"is {file_kind(st.st_mode)}, not a regular file; choose another "
                          "output path (--overwrite replaces regular files only)")
    if not overwrite:
        raise OutputExistsError(path, "exists; pass --overwrite to replace it")


def _umask() -> int:
    """The process umask, read without changing it (os.umask would change it for every
    thread meanwhile: batch frames write in threads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def _reason(exc: OSError) -> str:
    """An OSError's reason, naming a full disk or quota as such."""
    if exc.errno == errno.ENOSPC:
        return "the disk is full (no space left on device); free space or choose another folder"
    if exc.errno == errno.EDQUOT:
        return "the disk quota is exceeded; free space or choose another folder"
    return exc.strerror or str(exc)


#: The suffix a temporary has between its creation and its writer's lock (:func:`_locked_temp`):
#: batch never takes such a file for a temporary, so one named like a temporary is always
#: locked while its writer lives.
_UNLOCKED_SUFFIX = ".new"


def temp_in_use(path) -> bool:
    """Whether a temporary made by :func:`atomic_path` may still be written by its writer (a
    live process, even a stopped one, holds an exclusive ``flock`` on it from creation to
    publication), so that removing it could break a write in progress. False means its
    writer is gone (killed, crashed, the machine rebooted): the file may be deleted."""
    try:
        fd = os.open(os.fspath(path), os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        return False
    except OSError:
        return True       # cannot tell (permissions): treat as in use
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:       # held by a live writer (or a lock we cannot take)
            return True
        # its writer locked it before giving it this name (_locked_temp): however young or
        # empty (a writer opens it with truncation and may write it only at close), it is
        # abandoned
        return False
    finally:
        os.close(fd)


def _locked_temp(path: str, folder: str, suffix: str) -> tuple[int, str]:
    """A new file beside ``path`` under a temporary's name, exclusively locked by this process
    (its fd and its path). ``mkstemp`` creates it under another name (a suffix batch ignores),
    the lock is taken, and only then is it linked under the temporary's name: a file named like
    a temporary whose lock can be taken is abandoned, whatever its age. The link never replaces
    a file (in a shared folder another user's name is left alone and a new name drawn)."""
    for _ in range(8):
        fd, new = tempfile.mkstemp(prefix="." + Path(path).stem + ".",
                                   suffix=".tmp" + suffix + _UNLOCKED_SUFFIX, dir=folder)
        tmp = new[:-len(_UNLOCKED_SUFFIX)]
        try:
            _lock(fd)
            try:
                os.link(new, tmp)
            except FileExistsError:
                _discard(fd, new)
                continue
            except OSError as exc:       # a file system without hard links
                if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK):
                    raise
                if os.path.lexists(tmp):
                    _discard(fd, new)
                    continue
                os.rename(new, tmp)
                return fd, tmp
            os.unlink(new)
        except BaseException:
            _discard(fd, new)
            raise
        return fd, tmp
    raise FileExistsError(errno.EEXIST, "every temporary name drawn was taken")


@dataclass
class _Temp:
    final: str
    path: str
    fd: int
    overwrite: bool


class PendingOutputs:
    """Finished, verified temporaries of one frame, published together by :meth:`publish`:
    a frame whose last file fails publishes none (the names it had already created are
    removed again). As a context manager it publishes on success; on an exception (or a
    call of :meth:`discard`) the temporaries are deleted and nothing is published."""

    def __init__(self):
        self._temps: list[_Temp] = []

    def _add(self, temp: _Temp) -> None:
        self._temps.append(temp)

    def publish(self) -> list[str]:
        done: list[_Temp] = []
        try:
            for t in self._temps:
                _publish(t)
                done.append(t)
        except BaseException:
            for t in done:
                _unpublish(t)
            raise
        finally:
            self.discard()
        return [t.final for t in done]

    def discard(self) -> None:
        for t in self._temps:
            _discard(t.fd, t.path)
        self._temps = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.publish()
        else:
            self.discard()
        return False


@contextlib.contextmanager
def atomic_path(path, *, overwrite: bool, suffix: str = ".exr", verify=None,
                pending: PendingOutputs | None = None):
    """Yield a temporary path beside ``path``; on success publish it as ``path``.

    The temporary is ``mkstemp``'s file (with the umask's permissions), exclusively locked
    from before it has a temporary's name until it is published (:func:`_locked_temp`,
    :func:`temp_in_use`). After the block it is flushed to disk
    (``fsync``: late write errors, a full disk or quota on network file systems, show there),
    checked to be still the file we created and, with ``verify`` (``verify(tmp, fd)`` returns
    None or what is wrong), complete. Then it is published: without ``overwrite`` never over
    an existing file, not even one that appeared meanwhile (``renameat2`` RENAME_NOREPLACE,
    else a hard link, else, on file systems with neither, a check and a rename); with it
    only over a regular file. With ``pending`` the verified temporary is handed over instead,
    to be published with the frame's other outputs. On any failure the temporary is removed
    and nothing is published.
    """
    path = os.fspath(path)
    check_output_target(path, overwrite)
    folder = check_output_folder(path)
    try:
        fd, tmp = _locked_temp(path, folder, suffix)
    except OSError as exc:
        raise OutputError(path, f"cannot create a file in {folder}: {_reason(exc)}") from None
    # The writer opens this file itself (with truncation). On ext4 a truncated file is written
    # back in close(); the fsync below writes it anyway, so that costs nothing extra.
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        yield tmp
        _finish(fd, tmp, path, verify)
    except BaseException as exc:
        full = isinstance(exc, (OutputError, OSError)) and _disk_full(fd)
        _discard(fd, tmp)
        if isinstance(exc, OSError) and not isinstance(exc, (OutputError, InputError)):
            raise OutputError(path, f"cannot write: {_reason(exc)}") from None
        if full and isinstance(exc, OutputError) and "the disk " not in exc.message:
            raise OutputError(exc.path, exc.message + "; the disk is full: free space or "
                              "choose another folder") from None
        raise
    temp = _Temp(path, tmp, fd, overwrite)
    if pending is not None:
        pending._add(temp)
        return
    try:
        _publish(temp)
    finally:
        _discard(fd, tmp)


def _lock(fd: int) -> None:
    """The writer's exclusive lock on its temporary (blocking: a stale check in another batch
    holds a shared lock for an instant). Where the file system has no locks (an NFS mount
    without a lock daemon) the file goes unlocked, and :func:`temp_in_use`, unable to lock it
    either, never calls it abandoned."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
    except OSError as exc:
        if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
            raise


def _discard(fd: int, tmp: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    with contextlib.suppress(OSError):
        os.close(fd)


def _disk_full(fd: int) -> bool:
    """Whether the file system of ``fd`` is out of space (or quota): a write of 64 KiB at the
    file's end fails with ENOSPC or EDQUOT (the file is a temporary about to be deleted)."""
    try:
        offset = os.fstat(fd).st_size
        left = 65536
        while left > 0:          # a short write: the next one says why
            n = os.pwrite(fd, bytes(left), offset)
            if n <= 0:
                return False
            offset += n
            left -= n
    except OSError as exc:
        return exc.errno in (errno.ENOSPC, errno.EDQUOT)
    return False


def _finish(fd: int, tmp: str, path: str, verify) -> None:
    """fsync, identity and ``verify`` checks of a finished temporary (see atomic_path)."""
    try:
        os.fsync(fd)
    except OSError as exc:
        raise OutputError(path, f"cannot write the file to disk: {_reason(exc)}") from None
    try:
        same = os.path.samestat(os.fstat(fd), os.stat(tmp))
    except OSError:
        same = False
    if not same:
        raise OutputError(path, f"its temporary {tmp} was removed or replaced while it was "
                          "written (by another process?); run it again")
    problem = verify(tmp, fd) if verify is not None else None
    if problem:
        hint = ("the disk is full: free space or choose another folder" if _disk_full(fd)
                else "is the disk full? Free space or choose another folder, and run it again")
        raise OutputError(path, f"the written file came out incomplete ({problem}); {hint}")


def _publish(t: _Temp) -> None:
    """Put the temporary ``t.path`` in place as ``t.final`` (see :func:`atomic_path`)."""
    try:
        if t.overwrite:
            check_output_target(t.final, True)   # a FIFO or folder that appeared meanwhile
            os.replace(t.path, t.final)
        else:
            _link_no_replace(t.path, t.final)
    except FileExistsError:
        raise OutputExistsError(t.final, "exists (it appeared while this output was being "
                                "written); pass --overwrite to replace it") from None
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(t.final, f"cannot put the finished file in place: {_reason(exc)}") from None


def _unpublish(t: _Temp) -> None:
    """Remove ``t.final`` again if it is still the file this write created (an output it
    replaced with ``overwrite`` cannot be brought back: that one stays, complete)."""
    if t.overwrite:
        return
    with contextlib.suppress(OSError):
        if os.path.samestat(os.stat(t.final), os.fstat(t.fd)):
            os.unlink(t.final)


_NO_LINKS = {errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK, errno.ENOSYS,
             errno.EXDEV, errno.EACCES}


def _link_no_replace(tmp: str, final: str) -> None:
    """Rename ``tmp`` to ``final`` unless ``final`` exists (FileExistsError), atomically where
    the file system allows it."""
    if _renameat2_noreplace(tmp, final):
        return
    try:
        os.link(tmp, final)
    except FileExistsError:
        raise
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise
        # no hard links here (FAT, some network and FUSE file systems): check, then rename
        # (a file created in the instant between the two is replaced)
        if os.path.lexists(final):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), final) from None
        os.rename(tmp, final)
        return
    with contextlib.suppress(OSError):
        os.unlink(tmp)


_RENAME_NOREPLACE = 1
_AT_FDCWD = -100
_renameat2 = None


def _renameat2_noreplace(src: str, dst: str) -> bool:
    """``renameat2(src, dst, RENAME_NOREPLACE)``: True when done, False where the C library
    or the file system lacks it; FileExistsError when ``dst`` exists."""
    global _renameat2
    if _renameat2 is None:
        try:
            import ctypes

            fn = ctypes.CDLL(None, use_errno=True).renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                           ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (OSError, AttributeError, ImportError):
            _renameat2 = False
    if not _renameat2:
        return False
    import ctypes

    if _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), dst)


def write_exr(path, parts: list[ExrPart], *, overwrite: bool = False,
              pending: PendingOutputs | None = None) -> None:
    """Write ``parts`` (one or more) to ``path`` atomically and verified (see
    :func:`atomic_path`; with ``pending`` published later, with the frame's other outputs).
    Raises :class:`OutputError`."""
    path = os.fspath(path)
    for k, p in enumerate(parts):
        if "uint" in p.channel_formats and not all(f == "uint" for f in p.channel_formats):
            raise OutputError(path, f"part {k} mixes uint and half/float channels, which "
                              "OpenImageIO cannot write into one part")
    if len({bool(p.tile_width) for p in parts}) > 1:
        # OpenImageIO 3.2 cannot write parts that mix tiles and scanlines into one file (it
        # failed with a double free, or refused the second part): all go out as scanlines,
        # the same pixels in another storage layout
        warnings.warn("the file's parts mix tiled and scanline storage; all parts are written "
                      "as scanlines", SsaoPostWarning, stacklevel=2)
        parts = [dataclasses.replace(p, tile_width=0, tile_height=0) for p in parts]
    with atomic_path(path, overwrite=overwrite, verify=_verify_exr, pending=pending) as tmp:
        specs = [_spec_for(p) for p in parts]
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise OutputError(path, f"cannot create EXR writer: {_oiio_error()}")
        try:
            ok = out.open(tmp, specs) if len(specs) > 1 else out.open(tmp, specs[0])
            if not ok:
                raise OutputError(path, f"cannot open for writing: {_explain_write_error(out)}")
            for k, part in enumerate(parts):
                if k > 0 and not out.open(tmp, specs[k], "AppendSubimage"):
                    raise OutputError(path, f"cannot add part {k}: {_explain_write_error(out)}")
                if not _write_pixels(out, part, specs[k]):
                    raise OutputError(path, f"cannot write pixels: {_explain_write_error(out)}")
        finally:
            closed = out.close()
        if not closed:
            raise OutputError(path, f"cannot finish writing: {_explain_write_error(out)}")


#: Scanlines per chunk by OpenEXR's compression number (NONE, RLE, ZIPS, ZIP, PIZ, PXR24,
#: B44, B44A, DWAA, DWAB); files with another compression declare their chunkCount or are
#: read back.
_EXR_CHUNK_LINES = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}


class _Short(Exception):
    pass


def _level_sizes(n: int, count: int, round_up: bool) -> list[int]:
    return [max(1, -(-n // (1 << k)) if round_up else n >> k) for k in range(count)]


def _level_count(n: int, round_up: bool) -> int:
    k = 0
    while (1 << (k + 1)) <= n:
        k += 1                              # floor(log2(n))
    if round_up and (1 << k) < n:
        k += 1
    return k + 1


class _Reader:
    """Little-endian reads from a file descriptor at a moving position; _Short past the end."""

    def __init__(self, fd: int):
        self.fd = fd
        self.pos = 0
        self.size = os.fstat(fd).st_size

    def read(self, n: int) -> bytes:
        b = os.pread(self.fd, n, self.pos)
        if len(b) < n:
            raise _Short
        self.pos += n
        return b

    def unpack(self, fmt: str) -> tuple:
        return struct.unpack(fmt, self.read(struct.calcsize(fmt)))

    def readz(self) -> bytes:
        """A NUL-terminated name (EXR names are at most 255 bytes)."""
        chunk = os.pread(self.fd, 256, self.pos)
        end = chunk.find(b"\0")
        if end < 0:
            raise _Short
        self.pos += end + 1
        return chunk[:end]

    def header(self) -> dict:
        """One part's header: {name: (type, value bytes)}; {} at the end of the headers."""
        attrs = {}
        while True:
            name = self.readz()
            if not name:
                return attrs
            typ = self.readz()
            (n,) = self.unpack("<i")
            if n < 0 or self.pos + n > self.size:
                raise _Short
            attrs[name] = (typ, self.read(n))


#: :func:`_part_layout`'s answer for a part it cannot check (deep data, no chunk count).
_READ_BACK = "read back"


def _part_layout(h: dict, flags: int, multipart: bool):
    """The chunks one part's header declares: (count, kind, rows per chunk, ymin, tile counts
    per level), a str naming what is wrong, or :data:`_READ_BACK`."""
    xmin, ymin, xmax, ymax = struct.unpack("<4i", h[b"dataWindow"][1])
    w, hgt = xmax - xmin + 1, ymax - ymin + 1
    comp = h[b"compression"][1][0]
    typ = h.get(b"type", (b"", b""))[1].rstrip(b"\0")
    if typ.startswith(b"deep"):
        return _READ_BACK
    tiled = typ == b"tiledimage" if multipart else bool(flags & 0x200)
    declared = struct.unpack("<i", h[b"chunkCount"][1])[0] if b"chunkCount" in h else None
    if tiled:
        tx, ty, mode = struct.unpack("<IIB", h[b"tiles"][1][:9])
        level_mode, round_up = mode & 0xF, bool(mode >> 4)
        if level_mode == 0:
            xs, ys = [w], [hgt]
        else:
            nx = _level_count(max(w, hgt) if level_mode == 1 else w, round_up)
            ny = nx if level_mode == 1 else _level_count(hgt, round_up)
            xs, ys = _level_sizes(w, nx, round_up), _level_sizes(hgt, ny, round_up)
        if level_mode == 1:
            levels = {(k, k): (-(-xs[k] // tx), -(-ys[k] // ty)) for k in range(len(xs))}
        else:
            levels = {(a, b): (-(-xs[a] // tx), -(-ys[b] // ty))
                      for b in range(len(ys)) for a in range(len(xs))}
        count = sum(a * b for a, b in levels.values())
        part = (count, "tiles", None, ymin, levels)
    else:
        rows = _EXR_CHUNK_LINES.get(comp)
        count = -(-hgt // rows) if rows else declared
        if count is None:
            return _READ_BACK
        part = (count, "lines", rows, ymin, None)
    if declared is not None and declared != count:
        return f"the header declares {declared} chunks, its windows {count}"
    return part


def _check_chunks(r: _Reader, layout: list, multipart: bool) -> str | None:
    """Read the offset tables after the headers and check every chunk they point to: past the
    tables, inside the file, the chunk header it should have (part, row or tile), no overlap."""
    tables = [r.unpack(f"<{c}Q") for c, *_ in layout]
    table_end = r.pos
    spans = []
    for k, ((count, kind, rows, ymin, levels), table) in enumerate(zip(layout, tables)):
        seen = set()
        for i, off in enumerate(table):
            if not table_end <= off < r.size:
                return f"part {k} chunk {i} of {count} is missing"
            r.pos = off
            if multipart and r.unpack("<i")[0] != k:
                return f"part {k} chunk {i} is damaged"
            if kind == "lines":
                (y,) = r.unpack("<i")
                if rows is not None and y != ymin + i * rows:
                    return f"part {k} chunk {i} is damaged"
            else:
                dx, dy, lx, ly = r.unpack("<4i")
                n = levels.get((lx, ly))
                if n is None or not (0 <= dx < n[0] and 0 <= dy < n[1]) \
                        or (dx, dy, lx, ly) in seen:
                    return f"part {k} tile chunk {i} is damaged"
                seen.add((dx, dy, lx, ly))
            (n_bytes,) = r.unpack("<i")
            if n_bytes <= 0 or r.pos + n_bytes > r.size:
                return f"part {k} chunk {i} of {count} is cut short"
            spans.append((off, r.pos + n_bytes))
    spans.sort()
    if any(a[1] > b[0] for a, b in zip(spans, spans[1:])):
        return "chunks overlap"
    return None


def _verify_exr(tmp: str, fd: int) -> str | None:
    """None if the EXR file at ``fd`` is whole, else what is wrong: every chunk its headers
    declare (every part, every tile and MIP level) must be in the offset table, point past
    the table, start with the chunk header it should (part, row or tile) and end inside the
    file, without overlapping another. Reads the headers and a few bytes per chunk; a file
    this cannot check (deep data, an unknown compression without a chunk count) is read back
    with OpenImageIO instead."""
    r = _Reader(fd)
    try:
        if r.read(4) != b"\x76\x2f\x31\x01":
            return "no EXR magic number"
        (flags,) = r.unpack("<I")
        multipart = bool(flags & 0x1000)
        if flags & 0x800:
            return _read_back(tmp)
        headers = []
        while True:
            h = r.header()
            if not h:
                break
            headers.append(h)
            if not multipart:
                break
        if not headers:
            return "no header"
        layout = []
        for h in headers:
            part = _part_layout(h, flags, multipart)
            if part is _READ_BACK:
                return _read_back(tmp)
            if isinstance(part, str):
                return part
            layout.append(part)
        return _check_chunks(r, layout, multipart)
    except _Short:
        return f"cut short at {r.size} bytes"
    except (KeyError, struct.error, IndexError):
        return "a damaged header"


def _read_back(tmp: str) -> str | None:
    """None if OpenImageIO reads every pixel of every part of ``tmp``, else the error."""
    try:
        inp = oiio.ImageInput.open(tmp)
    except _OIIO_READ_ERRORS as exc:
        return f"unreadable: {exc}"
    if inp is None:
        return f"unreadable: {_oiio_error()}"
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            data = (inp.read_native_deep_image(sub, 0) if spec.deep
                    else inp.read_image(sub, 0, 0, spec.nchannels, "float"))
            if data is None:
                return f"part {sub} unreadable: {_oiio_error(inp)}"
            sub += 1
    except _OIIO_READ_ERRORS as exc:
        return f"unreadable: {exc}"
    finally:
        inp.close()
    return None


def _explain_write_error(out) -> str:
    msg = _oiio_error(out)
    if "No space" in msg or "ENOSPC" in msg:
        return msg + " (the disk is full: free space or choose another folder)"
    return msg


def write_channels(path, channels: dict, *, attributes: dict | None = None,
                   formats: dict | None = None, overwrite: bool = True,
                   pending: PendingOutputs | None = None) -> None:
    """Write a flat single-part EXR from ``{name: (H, W) array}`` (float unless ``formats``)."""
    names = tuple(channels)
    pixels = np.stack([np.asarray(channels[n], np.float32) for n in names], axis=-1)
    formats = formats or {}
    attrs = [(k, _attr_type(v), v) for k, v in (attributes or {}).items()]
    part = ExrPart(None, pixels, names, tuple(formats.get(n, "float") for n in names),
                   full_width=pixels.shape[1], full_height=pixels.shape[0], attributes=attrs)
    write_exr(path, [part], overwrite=overwrite, pending=pending)


def _attr_type(v) -> str:
    if isinstance(v, bool) or isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "string"
    arr = np.asarray(v)
    if arr.size == 16:
        return "matrix"
    if arr.size == 2 and arr.dtype.kind == "f":
        return "float2"
    raise TypeError(f"unsupported attribute value {v!r}")


def write_png(path, rgb: np.ndarray, *, overwrite: bool = True,
              pending: PendingOutputs | None = None) -> None:
    """Write an 8-bit PNG from a float array in [0, 1] of shape (H, W, 3) (display-referred),
    atomically and verified (see :func:`atomic_path`)."""
    path = os.fspath(path)
    data = np.clip(np.asarray(rgb, np.float32), 0.0, 1.0)
    if data.ndim == 2:
        data = data[:, :, None]
    data = np.ascontiguousarray(np.round(data * 255.0).astype(np.uint8))
    with atomic_path(path, overwrite=overwrite, suffix=".png", verify=_verify_png,
                     pending=pending) as tmp:
        spec = oiio.ImageSpec(data.shape[1], data.shape[0], data.shape[2], "uint8")
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise OutputError(path, f"cannot write PNG: {_oiio_error()}")
        try:
            ok = out.open(tmp, spec) and out.write_image(data)
        finally:
            closed = out.close()
        if not (ok and closed):
            raise OutputError(path, f"cannot write PNG: {_explain_write_error(out)}")


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _verify_png(tmp: str, fd: int) -> str | None:
    """None if the PNG at ``fd`` is whole (OpenImageIO 3.2's PNG writer reports success when
    the disk fills up mid-file): the signature, then chunks whose lengths fit and whose CRCs
    match, from IHDR to a final IEND."""
    import zlib

    size = os.fstat(fd).st_size
    data = os.pread(fd, size, 0)
    if data[:8] != _PNG_SIGNATURE:
        return "no PNG signature"
    pos = 8
    while pos + 12 <= len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        end = pos + 12 + n
        if end > len(data):
            break
        if zlib.crc32(data[pos + 4:end - 4]) != int.from_bytes(data[end - 4:end], "big"):
            return f"its {kind.decode('latin-1')} chunk is damaged"
        if pos == 8 and kind != b"IHDR":
            return "no IHDR chunk"
        pos = end
        if kind == b"IEND":
            return None if pos == len(data) else "data after its IEND chunk"
    return f"cut short at {size} bytes"


#: The last 12 bytes of every PNG file: the IEND chunk (length 0, type, CRC).
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def png_complete(path) -> bool:
    """Whether the file at ``path`` ends with a PNG's closing IEND chunk."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < len(_PNG_END):
                return False
            fh.seek(-len(_PNG_END), os.SEEK_END)
            return fh.read() == _PNG_END
    except OSError:
        return False


def linear_to_srgb(rgb: np.ndarray) -> np.ndarray:
    """Scene-linear Rec.709 to sRGB-encoded display values via OpenImageIO's colour config."""
    data = np.ascontiguousarray(np.clip(rgb, 0.0, 1.0), dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    buf = oiio.ImageBuf(data)
    nch = data.shape[2]
    res = oiio.ImageBufAlgo.colorconvert(buf, "linear", "sRGB") if nch >= 3 else None
    if res is None or res.has_error:
        # single channel: apply the sRGB curve via a 3-channel copy
        rgb3 = np.repeat(data[:, :, :1], 3, axis=2)
        res = oiio.ImageBufAlgo.colorconvert(oiio.ImageBuf(rgb3), "linear", "sRGB")
        return res.get_pixels(oiio.FLOAT)[:, :, 0]
    return res.get_pixels(oiio.FLOAT)


def set_io_threads(n: int) -> None:
    """Threads OpenImageIO (and OpenEXR inside it) may use in this process (batch workers
    share the cores, so each caps its I/O threads like its kernel threads)."""
    n = max(1, int(n))
    oiio.attribute("threads", n)
    oiio.attribute("exr_threads", n)


def get_io_threads() -> int:
    """OpenImageIO's current thread count (0: its default, every core)."""
    return int(oiio.get_int_attribute("threads"))


def oiio_version() -> str:
    """The OpenImageIO version in use (for bug reports)."""
    return str(oiio.__version__)


# --------------------------------------------------------------------------- --compression

#: OpenImageIO's name for a ``--compression`` alias.
COMPRESSION_ALIASES = {"htj2k": "htj2k256"}


@functools.lru_cache(maxsize=None)
def compression_supported(name: str) -> bool:
    """Whether this OpenImageIO/OpenEXR build writes compression ``name`` (it writes ZIP,
    silently, for a name it does not know): a one-pixel file, written and read back."""
    with tempfile.TemporaryDirectory(prefix="ssaopost-") as folder:
        path = os.path.join(folder, "probe.exr")
        spec = oiio.ImageSpec(1, 1, 1, "half")
        spec.attribute("compression", name)
        out = oiio.ImageOutput.create(path)
        if out is None or not out.open(path, spec):
            oiio.geterror()
            return False
        out.write_image(np.zeros((1, 1, 1), np.float32))
        out.close()
        inp = oiio.ImageInput.open(path)
        if inp is None:
            oiio.geterror()
            return False
        got = inp.spec().getattribute("compression")
        inp.close()
    return str(got).split(":")[0].lower() == name


def output_compression(compression: str) -> str:
    """OpenImageIO's spelling of a ``--compression`` value (``dwaa:45``, ``htj2k256``). Raises
    :class:`~ssaopost.errors.SettingsError` when this build cannot write it."""
    from ..errors import SettingsError
    from ..settings import check_compression_name

    name, colon, level = check_compression_name(compression).partition(":")
    name = COMPRESSION_ALIASES.get(name, name)
    if not compression_supported(name):
        raise SettingsError("--compression", compression,
                            f"this OpenImageIO build ({oiio.__version__}, "
                            f"{_openexr_library()}) cannot write it; use zip, zips, piz, rle, "
                            "none, dwaa or dwab")
    return name + colon + level


def _openexr_library() -> str:
    for entry in str(oiio.get_string_attribute("library_list")).split(";"):
        if entry.startswith("openexr:"):
            return entry.split(":", 1)[1]
    return "OpenEXR"


def with_compression(parts: list[ExrPart], compression: str | None) -> list[ExrPart]:
    """``parts`` to be written with ``compression`` instead of their own (None: unchanged)."""
    if compression is None:
        return parts
    name = output_compression(compression)
    drop = ("compression", "openexr:dwaCompressionLevel")
    return [dataclasses.replace(p, attributes=[a for a in p.attributes if a[0] not in drop]
                                + [("compression", "string", name)]) for p in parts]


def part_compression(part: ExrPart) -> str | None:
    """The compression a part was read with, as OpenImageIO names it (``dwaa:45``), or None."""
    name = part.attribute("compression")
    if not isinstance(name, str) or not name:
        return None
    level = part.attribute("openexr:dwaCompressionLevel")
    if name.split(":")[0] in ("dwaa", "dwab") and ":" not in name and level is not None:
        return f"{name}:{float(level):g}"
    return name


def read_grey_image(path) -> np.ndarray:
    """A picture of any format OpenImageIO reads (PNG, TIFF, EXR...) as one float32 (H, W)
    channel: the mean of its colour channels (alpha left out). InputError if unreadable."""
    path = os.fspath(path)
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(path, f"cannot open image: {_oiio_error()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise InputError(path, f"cannot read image pixels: {_oiio_error(inp)}")
    finally:
        inp.close()
    pixels = np.asarray(pixels, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    ncol = spec.nchannels - 1 if spec.alpha_channel == spec.nchannels - 1 and spec.nchannels > 1 \
        else spec.nchannels
    return np.ascontiguousarray(pixels[..., :max(ncol, 1)].mean(axis=-1), dtype=np.float32)
