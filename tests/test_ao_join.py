"""Issue 20: two consecutive samples of a GTAO side are joined by the depth-buffer surface
between them only when one of their slabs (or JOIN_MIN_DEPTH * T) reaches across their depth
difference (``_kernels.gtao``). Joining every pair closer than the thickness T walled off the
space between a curved silhouette and a bump-mapped ground seen behind it (both slabs short:
curvature, and the bump normals' variation): the ground around a sphere resting on it was too
dark (mean error -0.017 where the ray-cast AO is under 0.9; -0.002 with the rule)."""

from __future__ import annotations

import numpy as np

from ssaopost.ao.gtao import compute_gtao
from ssaopost.measure import scenes as S
from ssaopost.measure.bench import ao_score_mask
from ssaopost.settings import AOSettings


def _sphere_on_ground():
    spec = S.SceneSpec(
        name="sphere_on_ground", description="a sphere resting on a ground plane",
        exercises="the ground seen below a curved silhouette",
        materials={"g": S.Material((0.5, 0.5, 0.5)), "s": S.Material((0.7, 0.7, 0.7))},
        primitives=(S.Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "g"),
                    S.Sphere((0.0, 2.0, 0.3), 0.3, "s")),
        eye=(0.0, 0.0, 1.2), target=(0.0, 2.0, 0.25), focal_length_mm=40.0, fstop=8.0,
        focus_point=(0.0, 2.0, 0.3), ao_distance_m=0.6)
    return S.render_scene(spec, 192, 108, ao_rays=256, dof_rays=1, aa_rays=1,
                          measure_noise=False)


def test_ground_around_a_sphere_resting_on_it_is_not_walled_off():
    r = _sphere_on_ground()
    depth = r.depth_view
    h, w = depth.shape
    pos = r.position_view.reshape(-1, 3).astype(np.float64)
    m = r.cam_to_world
    z_world = (pos @ m[:3, :3].T + m[:3, 3])[:, 2].reshape(h, w)
    ground = np.isfinite(depth) & (z_world < 1e-3)
    # bump-mapped ground: shading normals tilted by up to 3 degrees, per pixel (the ray-cast
    # truth keeps the geometric normal: the tilts average out over the region)
    yy, xx = np.mgrid[0:h, 0:w]
    tilt = 0.05 * np.stack((np.sin(1.9 * xx + 0.7 * yy), np.cos(1.3 * yy - 0.4 * xx),
                            np.zeros((h, w))), axis=-1)
    n = np.where(ground[..., None], r.normal_view + tilt, r.normal_view)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    n = np.where(np.isfinite(depth)[..., None], n, 0.0).astype(np.float32)
    ao = compute_gtao(depth, n, r.camera, AOSettings(quality="high"), 0.6).ao
    sel = ground & ao_score_mask(depth) & (r.ao < 0.9)
    assert sel.sum() > 2000                 # the occluded ground around the sphere
    err = ao[sel] - r.ao[sel]
    # with every pair under T joined: bias -0.017, mean |error| 0.021 (the ray-cast AO's own
    # noise averages out over the region: 256 rays per pixel)
    assert abs(float(err.mean())) < 0.008, float(err.mean())
    assert float(np.abs(err).mean()) < 0.018, float(np.abs(err).mean())
