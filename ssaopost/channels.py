"""Find the colour, depth and normal channels of an EXR, across parts.

Detection looks for the usual spellings: colour ``R,G,B[,A]`` or ``<layer>.R/G/B[/A]`` (a
Combined/beauty/rgba layer first); depth ``Z``, ``depth``, ``depth.Z``, ``<layer>.Depth.Z``
(any case); normals ``N.X/Y/Z``, ``N.R/G/B``, ``normal(s).X/Y/Z``, ``<layer>.Normal.X/Y/Z``
(any case). Explicit names from :class:`~ssaopost.settings.ChannelMap` override detection.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ChannelNotFoundError
from .exr import ExrImage
from .settings import ChannelMap

_COLOR_LAYER_HINTS = ("combined", "beauty", "rgba", "color", "colour", "image")
_DEPTH_LEAVES = ("z", "depth", "depth.z", "depth.v", "z.z", "zdepth", "z.v")
_NORMAL_LAYERS = ("n", "normal", "normals", "nn")
_NORMAL_SUFFIXES = (("x", "y", "z"), ("r", "g", "b"))
_DATA_LAYERS = ("depth", "normal", "normals", "n", "p", "position", "ao", "ambient occlusion",
                "uv", "vector", "motion", "crypto", "id")


@dataclass(frozen=True)
class ChannelRef:
    part: int
    name: str


@dataclass(frozen=True)
class Roles:
    color: tuple[ChannelRef, ...]                    # 3 or 4
    depth: ChannelRef
    normals: tuple[ChannelRef, ChannelRef, ChannelRef] | None
    ao_layer: tuple[ChannelRef, ChannelRef, ChannelRef] | None = None

    @property
    def color_part(self) -> int:
        return self.color[0].part


def _split(name: str):
    if "." in name:
        layer, leaf = name.rsplit(".", 1)
        return layer, leaf
    return "", name


def _available(image: ExrImage) -> str:
    names = [n for _k, n in image.channels()]
    text = ",".join(names[:40])
    return text + (f",... ({len(names)} in all)" if len(names) > 40 else "")


def _lookup(image: ExrImage, name: str, role: str, flag: str) -> ChannelRef:
    for k, n in image.channels():
        if n == name:
            return ChannelRef(k, n)
    raise ChannelNotFoundError(image.path, f"no {role} channel {name!r}; available: "
                               f"{_available(image)}; check {flag}")


def _find_color(image: ExrImage):
    candidates = []
    for k, part in enumerate(image.parts):
        by_layer = {}
        for n in part.channel_names:
            layer, leaf = _split(n)
            by_layer.setdefault(layer, {})[leaf.upper()] = n
        for layer, leaves in by_layer.items():
            if all(c in leaves for c in "RGB"):
                low = layer.lower()
                leaf_low = low.rsplit(".", 1)[-1]
                if layer == "":
                    rank = 0
                elif any(h in leaf_low for h in _COLOR_LAYER_HINTS):
                    rank = 1
                elif leaf_low in _DATA_LAYERS or any(d in leaf_low for d in ("normal", "depth", "occlusion", "position")):
                    continue
                else:
                    rank = 2
                refs = [ChannelRef(k, leaves[c]) for c in "RGB"]
                if "A" in leaves:
                    refs.append(ChannelRef(k, leaves["A"]))
                candidates.append((rank, k, tuple(refs)))
    if not candidates:
        return None
    candidates.sort(key=lambda t: (t[0], t[1]))
    return candidates[0][2]


def _find_depth(image: ExrImage):
    best = None
    for k, n in image.channels():
        low = n.lower()
        layer, leaf = _split(low)
        score = None
        if low in ("z", "depth"):
            score = 0
        elif low in _DEPTH_LEAVES:
            score = 1
        elif leaf in ("z", "v") and layer.rsplit(".", 1)[-1] in ("depth", "z", "zdepth"):
            score = 2
        elif leaf == "depth":
            score = 3
        if score is not None and (best is None or score < best[0]):
            best = (score, ChannelRef(k, n))
    return None if best is None else best[1]


def _find_normals(image: ExrImage):
    best = None
    for k, part in enumerate(image.parts):
        by_layer = {}
        for n in part.channel_names:
            layer, leaf = _split(n)
            by_layer.setdefault(layer, {})[leaf.lower()] = n
        for layer, leaves in by_layer.items():
            last = layer.rsplit(".", 1)[-1].lower()
            if last not in _NORMAL_LAYERS:
                continue
            for suffix in _NORMAL_SUFFIXES:
                if all(s in leaves for s in suffix):
                    score = (0 if layer == last else 1, _NORMAL_SUFFIXES.index(suffix))
                    refs = tuple(ChannelRef(k, leaves[s]) for s in suffix)
                    if best is None or score < best[0]:
                        best = (score, refs)
    return None if best is None else best[1]


def find_roles(image: ExrImage, channel_map: ChannelMap) -> Roles:
    """Resolve every role; raise :class:`ChannelNotFoundError` naming what is there."""
    if channel_map.color is not None:
        color = tuple(_lookup(image, n, "colour", "--color-channels") for n in channel_map.color)
    else:
        color = _find_color(image)
        if color is None:
            raise ChannelNotFoundError(image.path, "no colour channels (R,G,B); available: "
                                       f"{_available(image)}; name them with --color-channels")
    if channel_map.depth is not None:
        depth = _lookup(image, channel_map.depth, "depth", "--depth-channel")
    else:
        depth = _find_depth(image)
        if depth is None:
            raise ChannelNotFoundError(image.path, "no depth channel (Z, depth.Z, <layer>.Depth.Z); "
                                       f"available: {_available(image)}; name it with --depth-channel")
    if channel_map.normals is not None:
        normals = tuple(_lookup(image, n, "normal", "--normal-channels") for n in channel_map.normals)
    else:
        normals = _find_normals(image)
    ao_layer = None
    if channel_map.ao_layer is not None:
        prefix = channel_map.ao_layer
        refs = []
        for leaf in "RGB":
            name = f"{prefix}.{leaf}"
            refs.append(_lookup(image, name, "AO layer", "--ao-channels"))
        ao_layer = tuple(refs)
    return Roles(color, depth, normals, ao_layer)
