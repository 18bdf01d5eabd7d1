"""Versions of everything that shapes a result, for bug reports."""

from __future__ import annotations

import platform
import sys


def versions() -> dict:
    import numba
    import numpy
    import OpenImageIO

    from . import __version__

    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = "not yet initialised"
    return {
        "ssaopost": __version__, "python": sys.version.split()[0],
        "platform": platform.platform(), "numpy": numpy.__version__, "numba": numba.__version__,
        "llvmlite": __import__("llvmlite").__version__, "OpenImageIO": OpenImageIO.__version__,
        "numba threads": numba.get_num_threads(), "numba threading layer": layer,
    }


def versions_text() -> str:
    return "\n".join(f"{k}: {v}" for k, v in versions().items())
