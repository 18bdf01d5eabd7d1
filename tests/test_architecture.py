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
                 if _imports(p, "OpenImageIO") and p != LIB / "io" / "exr.py"]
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


# ----------------------------------------------------------------------------- layering

#: What each subpackage may import from the library (besides itself): the product reads
#: files (io), interprets them (geometry), computes effects (ao, dof) and runs frames (frames);
#: measure/ sits on top and nothing in the product imports it. _kernels is the numba boundary.
BASE = {"errors", "settings", "_versions"}
ALLOWED = {
    "_kernels": set(),
    "io": {"errors", "settings"},
    "geometry": {"errors", "settings", "_kernels"},
    "ao": {"errors", "settings", "_kernels", "geometry"},
    # (dof reads the --aperture-image picture through io/exr.py)
    "dof": {"errors", "settings", "_kernels", "geometry", "io"},
    "frames": {"errors", "settings", "_versions", "_kernels", "io", "geometry", "ao", "dof", "(top)"},
    "measure": {"errors", "settings", "_versions", "_kernels", "io", "geometry", "ao", "dof",
                "frames", "(top)"},
    "errors": set(),
    "settings": {"errors"},
    "_versions": {"(top)", "_kernels", "io"},
    "(top)": {"errors", "settings"},
}


def _module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _library_imports(path):
    """Every ssaopost module ``path`` imports, at module level or inside functions."""
    import ast

    mod = _module_name(path)
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [target] + [f"{target}.{a.name}" for a in node.names]
            out.update(n for n in names if n.startswith("ssaopost"))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("ssaopost"))
    return out


def _layer(module):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "(top)"


def _is_module(dotted):
    rel = Path(*dotted.split("."))
    return (ROOT / rel).with_suffix(".py").exists() or (ROOT / rel / "__init__.py").exists()


def test_subpackages_import_only_lower_layers():
    offenders = []
    for p in _sources(LIB):
        own = _layer(_module_name(p))
        for target in _library_imports(p):
            if not _is_module(target):
                continue
            layer = _layer(target)
            if layer != own and layer not in ALLOWED[own]:
                offenders.append(f"{_module_name(p)} imports {target}")
    assert offenders == []


def test_measure_is_never_imported_by_the_product_or_cli_commands_but_bench():
    offenders = [str(p) for p in _sources(LIB) + _sources(ROOT / "cli")
                 if _layer(_module_name(p)) != "measure" and p.name != "bench.py"
                 and any(_layer(t) == "measure" for t in _library_imports(p))]
    assert offenders == []


def test_io_imports_no_kernels():
    offenders = [str(p) for p in _sources(LIB / "io")
                 if any(t.startswith("ssaopost._kernels") for t in _library_imports(p))
                 or _imports(p, "numba")]
    assert offenders == []


def test_layer_table_is_complete():
    layers = {_layer(_module_name(p)) for p in _sources(LIB)}
    assert layers <= set(ALLOWED), layers - set(ALLOWED)
    # the rule above is not vacuous: the product's layers are all there
    assert {"io", "geometry", "ao", "dof", "frames", "measure", "_kernels"} <= layers


def test_import_ssaopost_loads_neither_numba_nor_openimageio():
    import subprocess
    import sys

    code = ("import sys, ssaopost, ssaopost.settings, ssaopost.errors; "
            "print(sorted(m for m in ('numba', 'OpenImageIO') if m in sys.modules)); "
            "ssaopost.process_file; print('numba' in sys.modules); "
            "ssaopost.compute_ao; print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split()
    # the package and its settings load nothing heavy; process_file compiles nothing until a
    # frame needs it; the array functions import their kernels
    assert out == ["[]", "False", "True"]


def test_public_api_resolves():
    import ssaopost

    for name in ssaopost.__all__:
        assert getattr(ssaopost, name) is not None, name
    assert "process_file" in dir(ssaopost)


def test_every_subpackage_is_installed():
    """A subpackage missing from pyproject's list imports from a checkout but not once installed."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {_module_name(p.parent / "__init__.py") for p in LIB.rglob("__init__.py")}
    assert found <= listed, found - listed


def test_every_relative_import_resolves():
    """A module moved between subpackages keeps no relative import that now points nowhere (it
    would fail only when its function runs)."""
    import ast

    missing = []
    for p in _sources(LIB):
        pkg = _module_name(p).split(".")
        if p.name != "__init__.py":
            pkg = pkg[:-1]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg[:len(pkg) - (node.level - 1)]
                target = ".".join(base + (node.module.split(".") if node.module else []))
                if not _is_module(target):
                    missing.append(f"{p.relative_to(ROOT)}:{node.lineno} {target}")
    assert missing == []
