"""Depth of field of one frame: focus, circle of confusion and the method dispatch.

Methods: ``lens`` (layered scatter-as-gather matching a thin-lens render;
:mod:`ssaopost.dof.lens`) and ``gather`` (the paper's square CoC gather;
:mod:`ssaopost.dof.gather`). The optics (CoC, focus) are in :mod:`ssaopost.dof.optics`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..geometry.camera import DEFAULT_FSTOP, Camera
from ..settings import DOFSettings
from .gather import apply_gather_dof
from .optics import LensConstants, compute_coc, resolve_focus


@dataclass
class DOFResult:
    color: np.ndarray            # (H, W, C) float32
    coc_px: np.ndarray           # (H, W) float32 signed diameter
    focus_distance: float
    fstop: float
    lens: LensConstants








def apply_dof(color: np.ndarray, depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
              *, header_focus: float | None = None, header_fstop: float | None = None,
              centre=None, overwrite_input: bool = False) -> DOFResult:
    """Depth of field of one frame. ``color`` (H, W, C) float32 scene-linear; input unchanged
    unless ``overwrite_input`` (then the lens method may reuse it for the result, saving a
    frame-sized buffer; the values are the same).

    ``centre``: array pixel of the display window's centre, for the centre autofocus."""
    focus, _source = resolve_focus(depth_view, camera, settings, header_focus, centre)
    fstop = settings.fstop or header_fstop or DEFAULT_FSTOP
    coc, lens = compute_coc(depth_view, camera, settings, focus, fstop)
    if settings.method == "gather":
        out = apply_gather_dof(color, depth_view, coc)
    else:
        from .axial_ca import axial_lens_dof, exact_axial_lens_dof
        from .lens import apply_lens_dof

        lens_settings = dataclasses.replace(settings, max_coc_px=lens.max_coc_px)
        if settings.axial_ca != 0.0 and settings.axial_ca_exact:
            out = exact_axial_lens_dof(color, depth_view, coc, lens_settings,
                                       lens.coc_at_infinity_px)
        elif settings.axial_ca != 0.0:
            out = axial_lens_dof(color, depth_view, coc, lens_settings, lens.coc_at_infinity_px,
                                 overwrite_input=overwrite_input)
        else:
            out = apply_lens_dof(color, depth_view, coc, lens_settings,
                                 overwrite_input=overwrite_input)
    return DOFResult(out, coc, focus, fstop, lens)
