"""Versions of everything that shapes a result, for bug reports."""

from __future__ import annotations

import platform
import sys
from importlib import metadata


def _dist_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def versions() -> dict:
    import numpy

    from . import __version__
    from ._kernels._jit import threading_info
    from .io.exr import oiio_version

    info = {"ssaopost": __version__, "python": sys.version.split()[0],
            "platform": platform.platform(), "numpy": numpy.__version__,
            "numba": _dist_version("numba"), "llvmlite": _dist_version("llvmlite"),
            "OpenImageIO": oiio_version()}
    info.update(threading_info())
    return info


def versions_text() -> str:
    return "\n".join(f"{k}: {v}" for k, v in versions().items())
