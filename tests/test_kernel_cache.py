"""One compile for every entry point: the CLI and the Python API reach each kernel with the
same signatures and find each other's entries in numba's cache, also when the API imports
another copy of the package (``python`` started in a checkout beside the installed copy, as
after the README's ``pip install .``). Each path runs in a fresh process, so a signature
compiled by one is not seen by the other through this process's dispatchers."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import pytest

import ssaopost

needs_jit = pytest.mark.skipif(numba.config.DISABLE_JIT,
                               reason="no compiled signatures without the JIT")

# Every dispatcher of ssaopost._kernels that this process resolved a call through: the
# signatures, and how many of them it compiled (cache misses) rather than loaded.
_DUMP = r"""
def _dump():
    import importlib, json, pkgutil, sys
    import ssaopost
    import ssaopost._kernels as K
    from numba.core.dispatcher import Dispatcher
    used, compiled = {}, {}
    for m in pkgutil.iter_modules(K.__path__):
        mod = importlib.import_module(f"ssaopost._kernels.{m.name}")
        for name, obj in sorted(vars(mod).items()):
            d = obj if isinstance(obj, Dispatcher) else getattr(obj, "rows", None)
            if not isinstance(d, Dispatcher) or d.py_func.__module__ != mod.__name__:
                continue
            st = d.stats
            sigs = sorted(str(s) for s in set(st.cache_hits) | set(st.cache_misses))
            if sigs:
                used[f"{m.name}.{name}"] = sigs
            if st.cache_misses:
                compiled[f"{m.name}.{name}"] = sorted(str(s) for s in st.cache_misses)
    print(json.dumps({"package": ssaopost.__file__, "used": used, "compiled": compiled}))
"""

_CLI = _DUMP + r"""
import sys
import ssaopost
from click.testing import CliRunner
from ssaopost_cli.main import cli
r = CliRunner().invoke(cli, ["apply", sys.argv[1], "-o", sys.argv[2], "--overwrite",
                             "--fov", "60", "--fstop", "2", "--focus-distance", "3"])
assert r.exit_code == 0, r.output
_dump()
"""

# The README's API section, from another copy of the package; the numbers as a user types
# them (Python ints where the CLI parses floats).
_API = _DUMP + r"""
import sys
sys.path.insert(0, sys.argv[3])
import ssaopost
from ssaopost.frames.pipeline import process_file
from ssaopost.settings import CameraSettings, DOFSettings, OutputSettings, Settings
process_file(sys.argv[1], sys.argv[2],
             Settings(camera=CameraSettings(fov_deg=60), dof=DOFSettings(fstop=2, focus_distance=3),
                      output=OutputSettings(overwrite=True)))
_dump()
"""


def _run(code, *args):
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@needs_jit
def test_cli_and_api_from_another_copy_share_the_kernels_signatures_and_cache(tmp_path,
                                                                             frame_file):
    copy = tmp_path / "checkout"
    shutil.copytree(Path(ssaopost.__file__).parent, copy / "ssaopost",
                    ignore=shutil.ignore_patterns("__pycache__"))
    _run(_CLI, frame_file, tmp_path / "c0.exr")          # (compiles on a cold cache)
    cli = _run(_CLI, frame_file, tmp_path / "c.exr")
    api = _run(_API, frame_file, tmp_path / "a.exr", copy)
    assert Path(api["package"]).parent == copy / "ssaopost"
    assert cli["used"], "no kernel ran"
    assert api["used"] == cli["used"]
    assert cli["compiled"] == {} and api["compiled"] == {}, \
        "a warm entry point compiled kernels: another signature, or another cache folder"


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["apply", "--help"],
                                  ["batch", "--help"], ["info", "--help"]])
def test_help_and_version_never_compile(args):
    code = ("import sys; from click.testing import CliRunner; from ssaopost_cli.main import cli; "
            f"r = CliRunner().invoke(cli, {args!r}); assert r.exit_code == 0, r.output; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False"      # numba not even imported: nothing can compile


def test_the_cache_folder_depends_on_the_kernel_sources_not_their_place(tmp_path, monkeypatch):
    from ssaopost import _kernels

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    here = _kernels.kernel_cache_dir()
    assert os.path.dirname(here) == str(tmp_path / "cache")
    copy = tmp_path / "copy"
    shutil.copytree(os.path.dirname(_kernels.__file__), copy / "ssaopost" / "_kernels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "ssaopost" / "__init__.py").write_text("")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import ssaopost._kernels as k; "
            "print(k.__file__); print(k.kernel_cache_dir())")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code, str(copy)], capture_output=True,
                         text=True, env=env, check=True).stdout.split()
    assert out[0].startswith(str(copy)) and out[1] == here
    # an edit to any kernel file (a helper another file's kernels inline) moves the folder
    with open(copy / "ssaopost" / "_kernels" / "noise.py", "a") as fh:
        fh.write("\n")
    out = subprocess.run([sys.executable, "-c", code, str(copy)], capture_output=True,
                         text=True, env=env, check=True).stdout.split()
    assert out[1] != here


def test_the_same_kernels_under_another_package_name_get_their_own_cache_folder(tmp_path,
                                                                               monkeypatch):
    # the cached signatures name the kernels' constants tuples by module (GTAOConstants): a
    # copy imported as another package (a benchmark's copy of another checkout) cannot load
    # them, so it must not share the folder (numba raises ModuleNotFoundError reading it)
    from ssaopost import _kernels

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    here = _kernels.kernel_cache_dir()
    copy = tmp_path / "copy"
    shutil.copytree(os.path.dirname(_kernels.__file__), copy / "otherpkg" / "_kernels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "otherpkg" / "__init__.py").write_text("")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import otherpkg._kernels as k; "
            "print(k.kernel_cache_dir())")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code, str(copy)], capture_output=True,
                         text=True, env=env, check=True).stdout.split()
    assert os.path.dirname(out[0]) == str(tmp_path / "cache") and out[0] != here


def test_a_partly_filled_cache_is_not_warm_for_the_stages_it_lacks(tmp_path, monkeypatch):
    """Another run's entries (other effects, a killed cold run) leave the stages it did not
    finish cold: the compile notice and the DOF helper still come."""
    from ssaopost import _kernels
    from ssaopost.frames import warmup
    from ssaopost.settings import Settings

    monkeypatch.delenv("NUMBA_DISABLE_JIT", raising=False)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    folder = Path(_kernels.kernel_cache_dir())
    folder.mkdir(parents=True)
    (folder / "gtao._gtao_rows-727.py311.nbi").write_bytes(b"")   # some entries
    s = Settings()
    assert _kernels.needs_compiling(warmup.stages(s))
    for stage in ("frame", "ao-gtao"):
        _kernels.mark_warm(stage)
    assert _kernels.needs_compiling(warmup.stages(s))             # the DOF was never run
    assert not _kernels.cache_is_warm((warmup.DOF_STAGE,))
    _kernels.mark_warm(warmup.DOF_STAGE)
    assert not _kernels.needs_compiling(warmup.stages(s))
    assert warmup.start_background_compile() is None              # warm: no helper


_INFO = _DUMP + r"""
import sys
from click.testing import CliRunner
from ssaopost_cli.main import cli
for args in (["info", sys.argv[1]], ["info", sys.argv[1], "--json"]):
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
if "numba" in sys.modules:
    _dump()
else:
    print('{"used": {}, "compiled": {}}')
"""


def test_info_never_runs_a_kernel(frame_file, tmp_path):
    """``ssaopost info`` on a cold cache compiles nothing: no dispatcher resolves a call (with
    the JIT disabled the dispatchers are plain functions: nothing to see, nothing compiles)."""
    import subprocess as sp

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = sp.run([sys.executable, "-c", _INFO, str(frame_file)], capture_output=True, text=True,
                 env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["used"] == {} and got["compiled"] == {}


def test_numpy_normals_equal_the_kernel(corner_scene):
    """The NumPy form info uses (numpy_only) against the kernel, on a scene with creases,
    silhouettes and sky."""
    import numpy as np

    from ssaopost._kernels import numpy_only
    from ssaopost.geometry.normals import reconstruct_normals

    cam, depth, _normals = corner_scene
    depth = depth.copy()
    depth[:3, :] = np.inf                            # sky
    depth[10:14, 20:24] *= 0.5                       # a floating block: silhouettes
    depth[5, 7] = np.nan                             # a hole
    kernel = reconstruct_normals(depth, cam)
    with numpy_only():
        ours = reconstruct_normals(depth, cam)
    assert ours.dtype == np.float32 and ours.shape == kernel.shape
    np.testing.assert_allclose(ours, kernel, atol=2e-6)
    assert (ours[:3] == 0).all()


def test_worker_processes_on_a_cold_cache_start_with_one_frame_alone():
    """Until a frame has come back without an error, one frame at a time (it compiles the
    kernels; the workers would otherwise each compile them at once); then all workers."""
    import threading
    import time
    from types import SimpleNamespace

    from ssaopost.frames.batch import ThreadWorkers, _pool_map

    lock = threading.Lock()
    running, peaks = [0], []

    def task(i):
        with lock:
            running[0] += 1
            peaks.append((i, running[0]))
        time.sleep(0.05)
        with lock:
            running[0] -= 1
        return SimpleNamespace(error="bad" if i == 0 else None)

    with ThreadWorkers(3, 1) as pool:
        got = sorted(i for i, _r in _pool_map(pool, task, list(range(8)), on_crash=None,
                                              first_alone=True))
    assert got == list(range(8))
    concurrency = dict(peaks)
    assert concurrency[0] == 1 and concurrency[1] == 1    # the failed first, then one more
    assert max(concurrency.values()) > 1                  # then in parallel
