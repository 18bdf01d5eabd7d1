"""The layering rules, checked on the source: where OpenImageIO, numba, click and tqdm may be
imported, and that numba flags are defined once."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "ssaopost"


def _sources(folder):
    return sorted(p for p in folder.rglob("*.py"))


def _imports(path, module):
    pattern = re.compile(rf"^\s*(import|from)\s+{module}\b", re.M)
    return bool(pattern.search(path.read_text()))


def test_openimageio_only_in_exr_module():
    offenders = [p for p in _sources(LIB) + _sources(ROOT / "cli")
                 if _imports(p, "OpenImageIO") and p != LIB / "exr.py"]
    assert offenders == []


def test_numba_only_in_kernels_package():
    offenders = [p for p in _sources(LIB) + _sources(ROOT / "cli")
                 if _imports(p, "numba") and LIB / "_kernels" not in p.parents]
    assert offenders == []


def test_library_never_imports_click_or_tqdm_and_never_prints():
    for p in _sources(LIB):
        text = p.read_text()
        assert not _imports(p, "click") and not _imports(p, "tqdm"), p
        code = [ln for ln in text.splitlines() if not ln.lstrip().startswith("#")]
        prints = [ln for ln in code if re.match(r"\s*print\(", ln)]
        # perf.py embeds a child-process script whose stdout is its result channel
        assert prints == [] or p.name == "perf.py", (p, prints)


def test_numba_flags_defined_once():
    for p in _sources(LIB) + _sources(ROOT / "cli"):
        if p == LIB / "_kernels" / "_jit.py":
            continue
        text = p.read_text()
        assert "fastmath=" not in text and "njit(" not in text, p
