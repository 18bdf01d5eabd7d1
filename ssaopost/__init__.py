"""ssaopost: ambient occlusion and depth of field for EXR renders, after the fact.

The public API, importable from the top level:

- :func:`process_file` (one EXR to one EXR, :mod:`ssaopost.frames.pipeline`),
  :func:`plan_jobs`, :func:`prepare_output_dir` and :func:`process_frames` (a sequence, :mod:`ssaopost.frames.batch`);
- :func:`compute_ao` and :func:`apply_dof`, the effects on arrays (:mod:`ssaopost.ao`,
  :mod:`ssaopost.dof`);
- the settings dataclasses (:mod:`ssaopost.settings`) and the errors (:mod:`ssaopost.errors`).

The subpackages: ``io`` (EXR, channels, metadata), ``geometry`` (camera, depth, normals),
``ao``, ``dof``, ``frames`` (one frame, sequences, workers), ``measure`` (reference scenes,
bench; never imported by the others) and ``_kernels`` (the numba kernels, private).

Importing this package does not import numba or OpenImageIO: the functions load on first use.
"""

__version__ = "0.1.0"

from .errors import (  # noqa: E402
    ChannelNotFoundError,
    InputError,
    OutputError,
    OutputExistsError,
    PathError,
    SettingsError,
    SsaoPostError,
    SsaoPostWarning,
    WorkerCrashError,
)
from .settings import (  # noqa: E402
    AOSettings,
    CameraSettings,
    ChannelMap,
    DOFSettings,
    OutputSettings,
    Settings,
)

#: Public functions and where they live, imported on first access (PEP 562).
_LAZY = {
    "process_file": ".frames.pipeline",
    "FrameResult": ".frames.pipeline",
    "plan_jobs": ".frames.batch",
    "prepare_output_dir": ".frames.batch",
    "process_frames": ".frames.batch",
    "FrameJob": ".frames.batch",
    "compute_ao": ".ao.dispatch",
    "AOResult": ".ao.dispatch",
    "apply_dof": ".dof.dispatch",
    "DOFResult": ".dof.dispatch",
}

__all__ = ["__version__", "AOSettings", "CameraSettings", "ChannelMap", "DOFSettings",
           "OutputSettings", "Settings", "SsaoPostError", "PathError", "InputError",
           "ChannelNotFoundError", "OutputError", "OutputExistsError", "SettingsError",
           "WorkerCrashError", "SsaoPostWarning", *_LAZY]


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ssaopost' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
