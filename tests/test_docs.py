"""The user's manual and docs/ stay navigable: every relative link and picture resolves to a
tracked file (and heading), no page points at ignored or absent paths, and the README keeps
the order and length of a manual. The renderer table's "found without flags" names are
checked against the channel detection itself."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ssaopost.io.channels import find_roles
from ssaopost.io.exr import ExrImage, ExrPart
from ssaopost.settings import ChannelMap

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README] + sorted((ROOT / "docs").glob("*.md"))

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
CODE_SPAN = re.compile(r"`[^`\n]*`")


def _tracked() -> set[str] | None:
    """Files git tracks (None outside a git checkout, e.g. an unpacked sdist)."""
    try:
        r = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return {p for p in r.stdout.decode().split("\0") if p}


def _prose(text: str) -> str:
    """The text without fenced code blocks and code spans (their brackets are not links)."""
    return CODE_SPAN.sub("", FENCE.sub("", text))


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.M)}


def _links(page: Path):
    for m in LINK.finditer(_prose(page.read_text(encoding="utf-8"))):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):   # http:, https:, mailto:
            continue
        yield target


def test_pages_exist():
    names = {p.name for p in PAGES}
    for name in ("methods.md", "accuracy.md", "performance.md", "conventions.md", "farm.md"):
        assert name in names, f"docs/{name} is missing"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_and_images_resolve(page):
    tracked = _tracked()
    bad = []
    for target in _links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        try:
            rel = dest.relative_to(ROOT).as_posix()
        except ValueError:
            bad.append(f"{target}: outside the repository")
            continue
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif dest.is_file() and tracked is not None and rel not in tracked:
            bad.append(f"{target}: not tracked by git")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {rel}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_ignored_or_absent_paths_and_no_dates(page):
    text = page.read_text(encoding="utf-8")
    ignored = "scratch" + "/"     # spelt apart so that this file does not name it either
    assert ignored not in text, f"{page.name} names {ignored} (git-ignored)"
    assert "../shared" not in text and "shared/refscenes" not in text, \
        f"{page.name} names the project's reference folder, which users do not have"
    dates = re.findall(r"\b20\d\d-\d\d-\d\d\b", text)
    assert not dates, f"{page.name} carries dates {dates}: state the result, not its history"


def test_readme_is_a_manual_in_order():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    heads = [h.lower() for h in re.findall(r"^## (.+)$", FENCE.sub("", text), re.M)]
    wanted = ["install", "renderer", "recipes", "options", "batch", "exit codes", "python api",
              "how accurate"]
    at = []
    for w in wanted:
        hits = [k for k, h in enumerate(heads) if w in h]
        assert hits, f"README has no section about {w!r}; sections: {heads}"
        at.append(hits[0])
    assert at == sorted(at), f"README sections out of order: {heads}"
    assert "docs/before_after.png" in text


def _image(names):
    return ExrImage("x.exr", [ExrPart(None, np.zeros((2, 2, len(names)), np.float32),
                                      tuple(names), ("float",) * len(names))])


# The README's "what your renderer must write" table: names it says are found without flags.
FOUND = {
    "blender": (["ViewLayer.Combined.R", "ViewLayer.Combined.G", "ViewLayer.Combined.B",
                 "ViewLayer.Combined.A", "ViewLayer.Depth.Z", "ViewLayer.Normal.X",
                 "ViewLayer.Normal.Y", "ViewLayer.Normal.Z", "ViewLayer.Position.X",
                 "ViewLayer.Position.Y", "ViewLayer.Position.Z"], "ViewLayer.Depth.Z"),
    "arnold": (["R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "P.X", "P.Y", "P.Z"], "Z"),
    "arnold_rgb": (["R", "G", "B", "A", "Z", "N.R", "N.G", "N.B", "P.R", "P.G", "P.B"], "Z"),
    "vray_z": (["R", "G", "B", "Z", "Normals.X", "Normals.Y", "Normals.Z"], "Z"),
    "vray_zdepth": (["R", "G", "B", "ZDepth", "Normals.R", "Normals.G", "Normals.B"], "ZDepth"),
    "redshift": (["R", "G", "B", "A", "Z.Z", "N.X", "N.Y", "N.Z", "P.X", "P.Y", "P.Z"], "Z.Z"),
    "karma": (["C.R", "C.G", "C.B", "C.A", "depth", "N.x", "N.y", "N.z", "P.x", "P.y", "P.z"],
              "depth"),
}


@pytest.mark.parametrize("renderer", sorted(FOUND))
def test_renderer_table_names_are_detected(renderer):
    names, depth = FOUND[renderer]
    roles = find_roles(_image(names), ChannelMap())
    assert roles.depth.name == depth
    assert roles.normals is not None
    assert [r.name.rsplit(".", 1)[-1] for r in roles.color[:3]] == ["R", "G", "B"]
    if any(n.startswith(("P.", "ViewLayer.Position")) for n in names):
        assert roles.position is not None


@pytest.mark.parametrize("names", [["R", "G", "B", "ZDepth.R", "VRayNormals.X", "VRayNormals.Y",
                                    "VRayNormals.Z"],
                                   ["R", "G", "B", "A", "WorldDepth.R", "WorldNormal.R",
                                    "WorldNormal.G", "WorldNormal.B"]])
def test_renderer_table_names_that_need_flags(names):
    """The table says these (V-Ray's ZDepth.R, Unreal's material layers) must be named."""
    from ssaopost.errors import ChannelNotFoundError

    with pytest.raises(ChannelNotFoundError, match="--depth-channel"):
        find_roles(_image(names), ChannelMap())


def test_no_tracked_file_names_the_ignored_scratch_folder():
    ignored = "scratch" + "/"
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    hits = [f for f in files if f != ".gitignore" and (ROOT / f).is_file()
            and ignored in (ROOT / f).read_text(encoding="utf-8", errors="ignore")]
    assert not hits, f"tracked files name {ignored} (git-ignored): {hits}"
