"""Find the colour, depth, normal (and position) channels of an EXR, across parts and views.

Detection looks for the usual spellings: colour ``R,G,B[,A]`` or ``<layer>.R/G/B[/A]`` (a
Combined/beauty/rgba layer first); depth ``Z``, ``depth``, ``depth.Z``, ``<layer>.Depth.Z``
(any case); normals ``N.X/Y/Z``, ``N.R/G/B``, ``normal(s).X/Y/Z``, ``<layer>.Normal.X/Y/Z``
(any case); positions ``P.X/Y/Z``, ``<layer>.Position.X/Y/Z``. Explicit names from
:class:`~ssaopost.settings.ChannelMap` override detection.

Views: a multi-view file either carries a ``multiView`` attribute (a list of view names, the
first being the default view; a channel ``[layer.]view.leaf`` belongs to ``view``, one with no
view component to the default view) or one ``view`` attribute per part. Only the selected view
(``ChannelMap.view``, default: the default view) is searched; channels are matched by their
name with the view component removed, so ``right.R`` is the right view's ``R``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ChannelNotFoundError
from ..settings import ChannelMap
from .exr import ExrImage

_COLOR_LAYER_HINTS = ("combined", "beauty", "rgba", "color", "colour", "image")
_DEPTH_LEAVES = ("z", "depth", "depth.z", "depth.v", "z.z", "zdepth", "z.v")
_NORMAL_LAYERS = ("n", "normal", "normals", "nn")
_POSITION_LAYERS = ("p", "position", "pworld", "pw", "p_world", "worldposition")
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
    position: tuple[ChannelRef, ChannelRef, ChannelRef] | None = None
    view: str | None = None
    albedo_layer: tuple[ChannelRef, ChannelRef, ChannelRef] | None = None

    @property
    def color_part(self) -> int:
        return self.color[0].part


@dataclass(frozen=True)
class Views:
    names: tuple[str, ...]       # empty: not a multi-view file
    default: str | None
    how: str | None              # 'multiView attribute' or 'view attribute per part'


def _split(name: str):
    if "." in name:
        layer, leaf = name.rsplit(".", 1)
        return layer, leaf
    return "", name


def _as_names(value) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, str):
        return tuple(v.strip() for v in value.replace(";", ",").split(",") if v.strip())
    try:
        return tuple(str(v) for v in value if str(v))
    except TypeError:
        return ()


def image_views(image: ExrImage) -> Views:
    """The views of a file (OpenEXR ``multiView``, or ``view`` per part)."""
    for part in image.parts:
        names = _as_names(part.attribute("multiView"))
        if names:
            return Views(names, names[0], "multiView attribute")
    per_part = []
    for part in image.parts:
        v = part.attribute("view")
        if isinstance(v, str) and v and v not in per_part:
            per_part.append(v)
    if per_part:
        return Views(tuple(per_part), per_part[0], "view attribute per part")
    return Views((), None, None)


def channel_view(name: str, views: Views) -> tuple[str | None, str]:
    """(view, name without the view component) of a channel of a ``multiView`` file."""
    comps = name.split(".")
    if len(comps) >= 2 and comps[-2] in views.names:
        return comps[-2], ".".join(comps[:-2] + comps[-1:])
    return views.default, name


def catalog(image: ExrImage, view: str | None = None):
    """Channels visible in ``view``: list of (part index, stored name, logical name).

    Raises :class:`ChannelNotFoundError` for a view the file does not have.
    """
    views = image_views(image)
    if view is not None and view not in views.names:
        have = ", ".join(views.names) if views.names else "none (not a multi-view file)"
        raise ChannelNotFoundError(image.path, f"no view {view!r}; views: {have}; check --view")
    selected = view if view is not None else views.default
    out = []
    for k, part in enumerate(image.parts):
        part_view = part.attribute("view")
        if isinstance(part_view, str) and part_view and selected is not None and part_view != selected:
            continue
        for n in part.channel_names:
            if views.how == "multiView attribute" and not (isinstance(part_view, str) and part_view):
                v, logical = channel_view(n, views)
                if v != selected:
                    continue
            else:
                logical = n
            out.append((k, n, logical))
    return out


def _available(image: ExrImage) -> str:
    names = [n for _k, n in image.channels()]
    text = ",".join(names[:40])
    return text + (f",... ({len(names)} in all)" if len(names) > 40 else "")


def _lookup(image: ExrImage, cat, name: str, role: str, flag: str) -> ChannelRef:
    for k, stored, logical in cat:
        if logical == name:
            return ChannelRef(k, stored)
    for k, n in image.channels():
        if n == name:
            return ChannelRef(k, n)
    raise ChannelNotFoundError(image.path, f"no {role} channel {name!r}; available: "
                               f"{_available(image)}; check {flag}")


def _by_part_layer(cat, upper: bool):
    """{(part, layer): {LEAF: stored name}} over the catalog's logical names."""
    groups: dict = {}
    for k, stored, logical in cat:
        layer, leaf = _split(logical)
        groups.setdefault((k, layer), {})[leaf.upper() if upper else leaf.lower()] = stored
    return groups


def _find_color(cat):
    candidates = []
    for (k, layer), leaves in _by_part_layer(cat, True).items():
        if not all(c in leaves for c in "RGB"):
            continue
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


def _find_depth(cat):
    best = None
    for k, stored, logical in cat:
        low = logical.lower()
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
            best = (score, ChannelRef(k, stored))
    return None if best is None else best[1]


def _find_vector(cat, layer_names):
    best = None
    for (k, layer), leaves in _by_part_layer(cat, False).items():
        last = layer.rsplit(".", 1)[-1].lower()
        if last not in layer_names:
            continue
        for suffix in _NORMAL_SUFFIXES:
            if all(s in leaves for s in suffix):
                score = (0 if layer == last else 1, _NORMAL_SUFFIXES.index(suffix), k)
                refs = tuple(ChannelRef(k, leaves[s]) for s in suffix)
                if best is None or score < best[0]:
                    best = (score, refs)
    return None if best is None else best[1]


def find_roles(image: ExrImage, channel_map: ChannelMap) -> Roles:
    """Resolve every role; raise :class:`ChannelNotFoundError` naming what is there."""
    view = getattr(channel_map, "view", None)
    cat = catalog(image, view)
    selected = view if view is not None else image_views(image).default
    if channel_map.color is not None:
        color = tuple(_lookup(image, cat, n, "colour", "--color-channels") for n in channel_map.color)
    else:
        color = _find_color(cat)
        if color is None:
            raise ChannelNotFoundError(image.path, "no colour channels (R,G,B); available: "
                                       f"{_available(image)}; name them with --color-channels")
    if channel_map.depth is not None:
        depth = _lookup(image, cat, channel_map.depth, "depth", "--depth-channel")
    else:
        depth = _find_depth(cat)
        if depth is None:
            raise ChannelNotFoundError(image.path, "no depth channel (Z, depth.Z, <layer>.Depth.Z); "
                                       f"available: {_available(image)}; name it with --depth-channel")
    if channel_map.normals is not None:
        normals = tuple(_lookup(image, cat, n, "normal", "--normal-channels") for n in channel_map.normals)
    else:
        normals = _find_vector(cat, _NORMAL_LAYERS)
    ao_layer = None
    if channel_map.ao_layer is not None:
        prefix = channel_map.ao_layer
        ao_layer = tuple(_lookup(image, cat, f"{prefix}.{leaf}", "AO layer", "--ao-channels")
                         for leaf in "RGB")
    albedo_layer = None
    if channel_map.albedo_layer is not None:
        prefix = channel_map.albedo_layer
        albedo_layer = tuple(_lookup(image, cat, f"{prefix}.{leaf}", "albedo layer",
                                     "--ao-albedo-channels") for leaf in "RGB")
    position = _find_vector(cat, _POSITION_LAYERS)
    return Roles(color, depth, normals, ao_layer, position, selected, albedo_layer)
