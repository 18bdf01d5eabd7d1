"""ssaopost: ambient occlusion and depth of field for EXR renders, after the fact.

The public API: :func:`ssaopost.pipeline.process_file` (one file to one file), the settings
dataclasses in :mod:`ssaopost.settings`, and the effect wrappers :func:`ssaopost.ssao.compute_ao`
and :func:`ssaopost.dof.apply_dof`. Importing this package does not import numba.
"""

__version__ = "0.1.0"

from .errors import (ChannelNotFoundError, InputError, OutputError, OutputExistsError,  # noqa: E402
                     SettingsError, SsaoPostError, SsaoPostWarning)
from .settings import AOSettings, CameraSettings, ChannelMap, DOFSettings, OutputSettings, Settings  # noqa: E402

__all__ = ["__version__", "AOSettings", "CameraSettings", "ChannelMap", "DOFSettings",
           "OutputSettings", "Settings", "SsaoPostError", "InputError", "ChannelNotFoundError",
           "OutputError", "OutputExistsError", "SettingsError", "SsaoPostWarning"]
