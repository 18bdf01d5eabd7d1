import numpy as np
import pytest

from ssaopost.errors import ChannelNotFoundError
from ssaopost.io.channels import find_roles
from ssaopost.io.exr import ExrImage, ExrPart
from ssaopost.settings import ChannelMap


def _image(*parts_channels):
    parts = []
    for names in parts_channels:
        parts.append(ExrPart(None, np.zeros((2, 2, len(names)), np.float32), tuple(names),
                             ("float",) * len(names)))
    return ExrImage("x.exr", parts)


@pytest.mark.parametrize("names, depth, normals", [
    (["A", "B", "G", "R", "Z", "N.X", "N.Y", "N.Z"], "Z", ("N.X", "N.Y", "N.Z")),
    (["R", "G", "B", "depth.Z", "N.x", "N.y", "N.z"], "depth.Z", ("N.x", "N.y", "N.z")),
    (["R", "G", "B", "Z", "N.R", "N.G", "N.B"], "Z", ("N.R", "N.G", "N.B")),
    (["ViewLayer.Combined.R", "ViewLayer.Combined.G", "ViewLayer.Combined.B", "ViewLayer.Depth.Z",
      "ViewLayer.Normal.X", "ViewLayer.Normal.Y", "ViewLayer.Normal.Z"], "ViewLayer.Depth.Z",
     ("ViewLayer.Normal.X", "ViewLayer.Normal.Y", "ViewLayer.Normal.Z")),
    (["R", "G", "B", "Z"], "Z", None),
])
def test_detection(names, depth, normals):
    roles = find_roles(_image(names), ChannelMap())
    assert roles.depth.name == depth
    assert (None if roles.normals is None else tuple(r.name for r in roles.normals)) == normals
    assert [r.name[-1] for r in roles.color[:3]] == ["R", "G", "B"]


def test_roles_across_parts_and_overrides():
    img = _image(["rgba.R", "rgba.G", "rgba.B", "rgba.A"], ["depth.Z"], ["normal.X", "normal.Y", "normal.Z"])
    roles = find_roles(img, ChannelMap())
    assert roles.color_part == 0 and roles.depth.part == 1 and roles.normals[0].part == 2
    roles = find_roles(_image(["R", "G", "B", "Z", "myz"]), ChannelMap(depth="myz"))
    assert roles.depth.name == "myz"


def test_missing_roles_list_available_channels():
    with pytest.raises(ChannelNotFoundError) as err:
        find_roles(_image(["R", "G", "B", "foo"]), ChannelMap())
    assert "available: R,G,B,foo" in str(err.value) and "--depth-channel" in str(err.value)
    with pytest.raises(ChannelNotFoundError, match="colour"):
        find_roles(_image(["Z"]), ChannelMap())
    with pytest.raises(ChannelNotFoundError, match="--normal-channels"):
        find_roles(_image(["R", "G", "B", "Z"]), ChannelMap(normals=("a", "b", "c")))
