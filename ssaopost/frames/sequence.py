"""Frame sequences: input expansion, sequence patterns (``#``, ``@``, ``%04d``, ``$F4``, views), frame
ranges (``1-10x2``) and farm chunks.
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from ..errors import InputError, SettingsError

# A frame list longer than this is almost certainly a typo (1-10000000); refuse it early.
MAX_FRAMES = 1_000_000


# A frame number in a file name: '#' runs (one digit each, a lone '#' unpadded), oiiotool's '@'
# runs (one digit each), printf's %04d / %d, Houdini's $F4 / $F (not $FF, $FPS, $FSTART...).
_PLACEHOLDER = re.compile(r"[#@]+|%(0?\d*)d|\$F(\d*)(?![A-Za-z0-9_])")


# oiiotool's view tokens: %V the view name, %v its first letter (shot.%V.####.exr).
_VIEW_TOKEN = re.compile(r"%[Vv]")


_FRAME_TOKEN = re.compile(r"^(-?\d+)(?:-(-?\d+)(?:[x:](\d+))?)?$")


def parse_frames(text: str) -> list[int]:
    """``"1001-1100"``, ``"1001-1100x2"`` (or ``:2``), ``"1,5,9-12"`` -> sorted unique frames."""
    frames: set[int] = set()
    tokens = [t for t in re.split(r"[,\s]+", str(text).strip()) if t]
    if not tokens:
        raise SettingsError("--frames", text, "is empty; expected e.g. 1001-1100 or 1-99x2")
    for tok in tokens:
        m = _FRAME_TOKEN.match(tok)
        if not m:
            raise SettingsError("--frames", text, f"cannot read {tok!r}; expected FIRST[-LAST[xSTEP]], "
                                "comma-separated, e.g. 1001-1100x2")
        first = int(m.group(1))
        last = int(m.group(2)) if m.group(2) is not None else first
        step = int(m.group(3)) if m.group(3) is not None else 1
        if last < first:
            raise SettingsError("--frames", text, f"{tok!r} ends before it starts")
        if step < 1:
            raise SettingsError("--frames", text, f"{tok!r}: the step must be at least 1")
        if (last - first) // step + 1 + len(frames) > MAX_FRAMES:
            raise SettingsError("--frames", text, f"selects more than {MAX_FRAMES} frames")
        frames.update(range(first, last + 1, step))
    return sorted(frames)


def parse_chunk(text: str) -> tuple[int, int]:
    """``"K/N"`` -> (K, N) with 1 <= K <= N."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m:
        raise SettingsError("--chunk", text, "expected K/N, e.g. 2/10 for the second of ten parts")
    k, n = int(m.group(1)), int(m.group(2))
    if not 1 <= k <= n:
        raise SettingsError("--chunk", text, "needs 1 <= K <= N")
    return k, n


def select_chunk(items: Sequence, k: int, n: int) -> list:
    """The K-th (1-based) of N contiguous parts of ``items``; part sizes differ by at most one,
    and the N parts are disjoint and together are ``items``."""
    count = len(items)
    return list(items[(k - 1) * count // n:k * count // n])


def frame_number(path) -> int | None:
    """The frame number of a file name: the last run of digits in its stem (``shot.1001.exr``)."""
    m = re.search(r"(\d+)(?!.*\d)", Path(path).stem)
    return int(m.group(1)) if m else None


@dataclass(frozen=True)
class SequencePattern:
    """``folder/prefix####suffix`` (or ``@@@@``, ``%04d``, ``$F4``); width 0 means unpadded."""

    text: str
    folder: str
    prefix: str
    suffix: str
    width: int

    def path(self, frame: int) -> str:
        digits = f"{abs(frame):0{self.width}d}" if self.width else str(abs(frame))
        return os.path.join(self.folder, f"{self.prefix}{'-' if frame < 0 else ''}{digits}{self.suffix}")

    def scan(self) -> list[tuple[int, str]]:
        """The existing frames of the pattern, as (frame, path), by frame number."""
        rx = re.compile(re.escape(self.prefix) + r"(-?\d+)" + re.escape(self.suffix) + r"$")
        found = []
        try:
            names = os.listdir(self.folder or ".")
        except OSError:
            return []
        for name in names:
            m = rx.match(name)
            if not m:
                continue
            digits = m.group(1).lstrip("-")
            if self.width and len(digits) < self.width:
                continue
            if not self.width and len(digits) > 1 and digits.startswith("0"):
                continue
            if self.width and len(digits) > self.width and digits.startswith("0"):
                continue
            found.append((int(m.group(1)), os.path.join(self.folder, name)))
        return sorted(found)


def parse_sequence(text: str) -> SequencePattern | None:
    """A sequence pattern (one ``#...`` run or ``%0Nd`` in the file name), or None."""
    folder, name = os.path.split(os.fspath(text))
    matches = list(_PLACEHOLDER.finditer(name))
    if not matches:
        return None
    if len(matches) > 1:
        raise InputError(text, "has more than one frame placeholder; use one of ####, @@@@, "
                         "%04d or $F4")
    m = matches[0]
    token = m.group(0)
    if token[0] in "#@":
        width = len(token)  # one digit each; a lone '#' or '@' is padding 1, i.e. unpadded
    elif token.startswith("$F"):
        width = int(m.group(2) or 0)
    else:
        width = int(m.group(1) or 0)
    return SequencePattern(os.fspath(text), folder, name[:m.start()], name[m.end():], width)


def substitute_view(text, view: str | None) -> str:
    """``text`` with oiiotool's view tokens replaced: ``%V`` by ``view``, ``%v`` by its first
    letter (``shot.%V.####.exr`` with view ``left``: ``shot.left.####.exr``). Raises
    :class:`InputError` when ``text`` has a token and no view is given."""
    text = os.fspath(text)
    if not _VIEW_TOKEN.search(text):
        return text
    if not view:
        raise InputError(text, "names a view (%V or %v); give the view with --view, e.g. --view left")
    return _VIEW_TOKEN.sub(lambda m: view if m.group(0) == "%V" else view[0], text)


def _natural_key(path: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", os.path.basename(path))] + [path]


def _visible_exr(name: str) -> bool:
    return not name.startswith(".") and name.lower().endswith(".exr")


def expand_inputs(inputs: Iterable, *, frames: Sequence[int] | None = None,
                  view: str | None = None) -> list[tuple[str, int | None]]:
    """(path, frame number) for every input, in argument order, each argument sorted.

    An argument is a sequence pattern (with ``frames``: exactly those frames, missing files
    included so that they are reported; without: the frames that exist), a folder (its visible
    ``*.exr`` files), a glob, or a file (a missing file is kept and fails as its frame). With
    ``frames``, other inputs keep only files whose frame number is selected. Hidden files
    (batch temporaries among them) are never inputs. ``%V`` / ``%v`` in an argument are
    replaced by ``view`` first (:func:`substitute_view`). Raises :class:`InputError` for a
    folder, glob or pattern that matches nothing.
    """
    return [(p, f) for p, f, _named in _expand(inputs, frames, view)]


def _expand(inputs, frames, view) -> list[tuple[str, int | None, bool]]:
    """:func:`expand_inputs`, each path with whether its argument named the view (%V/%v)."""
    wanted = set(frames) if frames is not None else None
    out: list[tuple[str, int | None, bool]] = []
    seen: set[str] = set()
    named = False

    def add(path, frame):
        key = os.path.realpath(path)
        if key not in seen:
            seen.add(key)
            out.append((path, frame, named))

    for arg in inputs:
        named = bool(_VIEW_TOKEN.search(os.fspath(arg)))
        arg = substitute_view(arg, view)
        pattern = parse_sequence(arg) if not os.path.exists(arg) else None
        if pattern is not None:
            if frames is not None:
                for f in frames:
                    add(pattern.path(f), f)
            else:
                found = pattern.scan()
                if not found:
                    raise InputError(arg, "no file matches this sequence pattern; check the "
                                     "folder and padding, or give --frames")
                for f, p in found:
                    add(p, f)
            continue
        if os.path.isdir(arg):
            paths = [os.path.join(arg, n) for n in os.listdir(arg) if _visible_exr(n)]
            if not paths:
                raise InputError(arg, "the folder holds no .exr files")
        elif glob.has_magic(arg):
            paths = [p for p in glob.glob(arg) if _visible_exr(os.path.basename(p))
                     and not os.path.isdir(p)]
            if not paths:
                raise InputError(arg, "no .exr file matches this pattern")
        else:
            paths = [arg]
        for p in sorted(paths, key=_natural_key):
            f = frame_number(p)
            if wanted is not None and f not in wanted:
                continue
            add(p, f)
    return out
