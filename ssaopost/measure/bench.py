"""Speed against error: every AO and DOF method at several quality levels on reference scenes
with ground truth, timed and scored. The library half of ``ssaopost bench`` (no printing).

A scene directory holds ``<scene>_pinhole.exr`` (R,G,B,A, Z, N.X/Y/Z and the ground-truth AO
channel ``AO``), ``<scene>_dof.exr`` (thin-lens colour), ``<scene>.json`` (camera, lens, AO
distance, noise of the references) and optionally ``<scene>_blender_defocus.exr``: the layout
of the Cycles scenes in ``shared/refscenes`` and of :mod:`ssaopost.measure.scenes`.

Metrics
-------
AO: RMSE, mean bias and PSNR of the AO map over scored pixels (geometry, minus a 2 px band
around sky and a 1 px band around depth jumps > 5 %, where a single-sample depth and a
pixel-averaged AO pass are not comparable), and xPSNR: PSNR after subtracting the reference's
own noise variance sigma^2 from the MSE. DOF: RMSE/PSNR/xPSNR of the composite RGB over all
pixels against the thin-lens render (AO off: the beauty already holds real occlusion), and
HDR-FLIP when the optional ``flip-evaluator`` package is installed. Time: median wall time of
the effect alone over repeats after a JIT warm-up, per megapixel, plus one 1920x1080 frame
(the scene upscaled 3x with the focal length in pixels scaled alike).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..dof.optics import LensConstants, coc_px
from ..geometry.camera import Camera, linearize_depth
from ..io.exr import read_exr
from ..settings import AOSettings, DOFSettings

#: Cap for PSNRs when the error is at or below the reference's own noise.
PSNR_CAP_DB = 80.0
#: Depth jump (relative) around which AO is not scored, and the band widths (px).
EDGE_REL_DEPTH = 0.05
SKY_BAND_PX = 2
EDGE_BAND_PX = 1


@dataclass
class BenchScene:
    name: str
    color: np.ndarray          # (H, W, 4) float32 pinhole beauty
    depth_view: np.ndarray     # (H, W) planar, +inf sky
    normal_view: np.ndarray    # (H, W, 3)
    camera: Camera
    ao_truth: np.ndarray | None
    ao_sigma: float
    ao_radius: float
    dof_truth: np.ndarray | None
    dof_sigma: float
    fstop: float
    focus_distance: float
    blender_defocus: np.ndarray | None = None
    blender_seconds: float | None = None
    max_coc_px: float = 0.0
    blades: int = 0                     # the lens's aperture (the JSON's dof block)
    blade_rotation_deg: float = 0.0
    aperture_ratio: float = 1.0         # Cycles' anamorphic ratio (the JSON's dof block)
    dof_alpha: np.ndarray | None = None          # thin-lens alpha, where the film is transparent
    blender_alpha: np.ndarray | None = None

    @property
    def megapixels(self) -> float:
        return self.depth_view.size / 1e6


def find_scenes(folder) -> list[str]:
    folder = Path(folder)
    return sorted(p.name[:-len("_pinhole.exr")] for p in folder.glob("*_pinhole.exr")
                  if (folder / (p.name[:-len("_pinhole.exr")] + ".json")).exists())


def _get(d, *path, default=None):
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def load_scene(folder, name) -> BenchScene:
    """Read one reference scene (see the module docstring for the layout)."""
    folder = Path(folder)
    meta = json.loads((folder / f"{name}.json").read_text())
    part = read_exr(folder / f"{name}_pinhole.exr").parts[0]
    h, w = part.height, part.width
    cam_meta = meta["camera"]
    f_px = float(cam_meta.get("focal_length_px") or
                 cam_meta["focal_length_mm"] / cam_meta["sensor_width_mm"] * w)
    pp = cam_meta.get("principal_point_px") or [w / 2, h / 2]
    camera = Camera(w, h, f_px, float(pp[0]), float(pp[1]), float(cam_meta["focal_length_mm"]),
                    float(cam_meta["sensor_width_mm"]))
    color = np.stack([part.channel(c) for c in "RGBA"], axis=-1)
    depth = linearize_depth(part.channel("Z"), "planar", camera)
    normals = np.stack([part.channel(c) for c in ("N.X", "N.Y", "N.Z")], axis=-1)
    ao_truth = part.channel("AO").copy() if "AO" in part.channel_names else None
    dof_path = folder / f"{name}_dof.exr"
    dof_truth = dof_alpha = blender_alpha = None
    if dof_path.exists():
        dp = read_exr(dof_path).parts[0]
        dof_truth = np.stack([dp.channel(c) for c in "RGB"], axis=-1)
        dof_alpha = dp.channel("A").copy() if "A" in dp.channel_names else None
    bd_path = folder / f"{name}_blender_defocus.exr"
    blender = None
    if bd_path.exists():
        bp = read_exr(bd_path).parts[0]
        blender = np.stack([bp.channel(c) for c in "RGB"], axis=-1)
        blender_alpha = bp.channel("A").copy() if "A" in bp.channel_names else None
    noise = meta.get("noise_floor", {})
    dof = meta.get("dof", {})
    return BenchScene(
        name=name, color=color, depth_view=depth, normal_view=normals, camera=camera,
        ao_truth=ao_truth, ao_sigma=float(_get(noise, "ao_pass", "per_render_sigma_estimate", default=0.0)),
        ao_radius=float(meta["ao_distance_m"]), dof_truth=dof_truth,
        dof_sigma=float(_get(noise, "dof_beauty_rgb", "per_render_sigma_estimate", default=0.0)),
        fstop=float(dof["fstop"]), focus_distance=float(dof["focus_distance_m"]),
        blender_defocus=blender,
        blender_seconds=_get(meta, "blender_defocus", "defocus_node_s_estimate"),
        max_coc_px=float(_get(dof, "predicted_coc_diameter_px", "max_over_geometry", default=0.0) or 0.0),
        blades=_blades(dof), blade_rotation_deg=float(dof.get("aperture_rotation_deg") or 0.0),
        aperture_ratio=float(dof.get("aperture_ratio") or 1.0),
        # the alpha is scored only where the film is transparent (elsewhere it is 1 throughout)
        dof_alpha=dof_alpha if dof_alpha is not None and float(color[..., 3].min()) < 1.0 else None,
        blender_alpha=blender_alpha)


def _blades(dof: dict) -> int:
    # a JSON's blade count below 3 (Cycles' 0) is a round aperture
    n = int(dof.get("aperture_blades") or 0)
    return n if n >= 3 else 0


# ----------------------------------------------------------------------------- metrics

def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    """Binary dilation by a (2r+1)^2 square."""
    h, w = mask.shape
    padded = np.pad(mask, r)
    out = np.zeros_like(mask)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            out |= padded[dy:dy + h, dx:dx + w]
    return out


def ao_score_mask(depth_view: np.ndarray) -> np.ndarray:
    """Pixels where AO is comparable with a pixel-averaged AO pass (see module docstring)."""
    geometry = np.isfinite(depth_view)
    z = np.where(geometry, depth_view, 0.0)
    jump = np.zeros_like(geometry)
    for axis in (0, 1):
        a = np.take(z, range(0, z.shape[axis] - 1), axis=axis)
        b = np.take(z, range(1, z.shape[axis]), axis=axis)
        rel = np.abs(a - b) > EDGE_REL_DEPTH * np.maximum(np.minimum(a, b), 1e-12)
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        j = np.pad(rel, pad)
        pad[axis] = (1, 0)
        j |= np.pad(rel, pad)
        jump |= j
    near_sky = _dilate(~geometry, SKY_BAND_PX)
    near_edge = _dilate(jump, EDGE_BAND_PX) if jump.any() else jump
    return geometry & ~near_sky & ~near_edge


def psnr_from_mse(mse: float, peak: float = 1.0) -> float:
    if mse <= 0:
        return PSNR_CAP_DB
    return min(PSNR_CAP_DB, 10.0 * math.log10(peak * peak / mse))


def error_stats(estimate: np.ndarray, truth: np.ndarray, sigma: float, mask=None) -> dict:
    e = (np.asarray(estimate, np.float64) - np.asarray(truth, np.float64))
    if mask is not None:
        e = e[mask]
    mse = float(np.mean(e * e)) if e.size else 0.0
    return {"rmse": math.sqrt(mse), "bias": float(np.mean(e)) if e.size else 0.0,
            "psnr": psnr_from_mse(mse), "xpsnr": psnr_from_mse(max(mse - sigma * sigma, 0.0))}


def flip_error(estimate: np.ndarray, truth: np.ndarray) -> float | None:
    """Mean HDR-FLIP, or None when the optional ``flip-evaluator`` package is missing."""
    try:
        import flip_evaluator as flip
    except ImportError:
        return None
    # HDR-FLIP takes non-negative radiance; filter ringing can leave small negative values
    ref = np.ascontiguousarray(np.maximum(truth, 0.0), np.float32)
    test = np.ascontiguousarray(np.maximum(estimate, 0.0), np.float32)
    _map, mean, _params = flip.evaluate(ref, test, "HDR")
    return float(mean)


def band_rmse_ratio(estimate, truth, mask, band_fraction=0.05) -> float:
    """RMSE in the outer ``band_fraction`` of the frame over the RMSE inside it."""
    h, w = mask.shape
    by, bx = max(1, int(round(h * band_fraction))), max(1, int(round(w * band_fraction)))
    band = np.zeros_like(mask)
    band[:by] = band[-by:] = True
    band[:, :bx] = band[:, -bx:] = True
    e = (estimate - truth) ** 2
    inner = e[mask & ~band]
    outer = e[mask & band]
    if inner.size == 0 or outer.size == 0:
        return float("nan")
    return math.sqrt(float(outer.mean())) / max(math.sqrt(float(inner.mean())), 1e-12)


# ----------------------------------------------------------------------------- methods

@dataclass(frozen=True)
class Point:
    effect: str      # 'ao' or 'dof'
    method: str
    quality: str
    settings: object


def method_points() -> list[Point]:
    """Every method at (at least) four quality levels."""
    pts = [Point("ao", "hemisphere", f"{n}spp", AOSettings(method="hemisphere", samples=n))
           for n in (8, 16, 32, 64)]
    pts += [Point("ao", "gtao", q, AOSettings(method="gtao", quality=q))
            for q in ("low", "medium", "high", "ultra")]
    pts += [Point("dof", "gather", f"stride{s}", ("gather", s)) for s in (4, 3, 2, 1)]
    # quality of the lens method: the largest CoC scattered at full resolution
    pts += [Point("dof", "lens", f"base{b}", DOFSettings(method="lens", lens_base_coc_px=float(b)))
            for b in LENS_BASE_POINTS]
    return pts


#: Lens-method quality points (``lens_base_coc_px``); 6 is the default.
LENS_BASE_POINTS = (2, 4, 6, 12)


def upscale(scene: BenchScene, factor: int) -> BenchScene:
    """The scene at ``factor`` times the resolution (pixel repeat; f_px scaled alike)."""
    def rep(a):
        return np.ascontiguousarray(np.repeat(np.repeat(a, factor, axis=0), factor, axis=1))

    c = scene.camera
    cam = Camera(c.width * factor, c.height * factor, c.f_px * factor, c.cx * factor,
                 c.cy * factor, c.focal_length_mm, c.sensor_width_mm)
    return dataclasses.replace(scene, color=rep(scene.color), depth_view=rep(scene.depth_view),
                               normal_view=rep(scene.normal_view), camera=cam, ao_truth=None,
                               dof_truth=None, blender_defocus=None)


def run_ao_confidence(point: Point, scene: BenchScene):
    """(AO, confidence or None) of an AO method point on a scene."""
    from ..ao.dispatch import compute_ao

    s = dataclasses.replace(point.settings, radius=scene.ao_radius)
    res = compute_ao(scene.depth_view, scene.normal_view, scene.camera, s, confidence=True)
    return res.ao, res.confidence


def run_point(point: Point, scene: BenchScene) -> np.ndarray:
    """Run one method point on a scene; returns the AO map or the DOF colour (RGB)."""
    if point.effect == "ao":
        from ..ao.dispatch import compute_ao

        s = dataclasses.replace(point.settings, radius=scene.ao_radius)
        return compute_ao(scene.depth_view, scene.normal_view, scene.camera, s).ao
    return dof_output(point, scene)[..., :3]


def dof_output(point: Point, scene: BenchScene) -> np.ndarray:
    """A DOF point's whole output (colour and alpha) on a scene, with the scene's lens (f-stop,
    focus, blades, their rotation and the aperture ratio from its JSON)."""
    lens = _lens(scene)
    coc = coc_px(scene.depth_view, lens)
    if isinstance(point.settings, tuple):
        from ..dof.gather import apply_gather_dof

        return apply_gather_dof(scene.color, scene.depth_view, coc, stride=point.settings[1])
    from ..dof.lens import apply_lens_dof

    s = dataclasses.replace(point.settings, fstop=scene.fstop, focus_distance=scene.focus_distance,
                            max_coc_px=_bench_max_coc(scene), blades=scene.blades,
                            blade_rotation_deg=scene.blade_rotation_deg,
                            aperture_ratio=scene.aperture_ratio)
    return apply_lens_dof(scene.color, scene.depth_view, coc, s)


#: Largest blur diameters (px) of the lens-DOF cost sweep (``blur_cost``); the issue's
#: flatness figure is the time at 64 px over the time at 4 px.
BLUR_SWEEP_PX = (4, 8, 16, 32, 64)


def blur_cost(scene: BenchScene, repeats: int, sweep=BLUR_SWEEP_PX) -> list[dict]:
    """Lens DOF time on one frame as the blur grows: the aperture opened until the frame's
    largest |CoC| is the last value of ``sweep``, then ``--max-coc`` set to each value (CoCs
    clamped to it, as the option does). The sweep's points are timed in interleaved rounds
    (median of ``repeats``), so the ratios between them share the machine's state."""
    from ..dof.lens import apply_lens_dof

    coc0 = coc_px(scene.depth_view, _lens(scene))
    peak = float(np.abs(coc0[np.isfinite(coc0)]).max()) if np.isfinite(coc0).any() else 0.0
    if peak > 0:
        coc0 = (coc0 * np.float32(max(sweep) / peak)).astype(np.float32)
    ao_s = _median_seconds(lambda: run_point(DEFAULT_AO_POINT, scene), repeats)
    runs = {}
    for target in sweep:
        s = DOFSettings(method="lens", fstop=scene.fstop, focus_distance=scene.focus_distance,
                        max_coc_px=float(target), blades=scene.blades,
                        blade_rotation_deg=scene.blade_rotation_deg,
                        aperture_ratio=scene.aperture_ratio)
        runs[target] = (np.clip(coc0, -target, target), s)
    times = {target: [] for target in sweep}
    for rnd in range(max(1, repeats) + 1):
        for target, (coc, s) in runs.items():
            t = time.perf_counter()
            apply_lens_dof(scene.color, scene.depth_view, coc, s)
            if rnd:                       # round 0 warms the JIT and the caches
                times[target].append(time.perf_counter() - t)
    rows = []
    for target in sweep:
        dof_s = statistics.median(times[target])
        rows.append({"scene": scene.name, "max_coc_px": float(target), "seconds": dof_s,
                     "seconds_with_ao": dof_s + ao_s})
    return rows


def run_blur_cost(scene_dirs, *, repeats: int = 5, progress=None) -> list[dict]:
    """:func:`blur_cost` on every scene of ``scene_dirs``."""
    rows = []
    for folder in scene_dirs:
        for name in find_scenes(folder):
            rows += blur_cost(load_scene(folder, name), repeats)
            if progress:
                progress(f"{name} DOF cost against blur")
    return rows


#: The default AO (what ``apply`` runs) for the frame-compute column of the blur sweep.
DEFAULT_AO_POINT = Point("ao", "gtao", "high", AOSettings())


def _median_seconds(fn, repeats: int) -> float:
    fn()  # JIT warm-up and caches
    times = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def blur_cost_table(rows) -> str:
    """Markdown: one line per scene, the lens DOF time at each max CoC, the ratio last / first
    for the DOF alone and for the frame's compute (default AO + DOF)."""
    by_scene: dict[str, list[dict]] = {}
    for r in rows:
        by_scene.setdefault(r["scene"], []).append(r)
    sweep = sorted({r["max_coc_px"] for r in rows})
    lo, hi = f"{sweep[0]:g}", f"{sweep[-1]:g}"
    head = ("| scene | " + " | ".join(f"DOF {c:g} px" for c in sweep)
            + f" | DOF {hi} / {lo} px | AO + DOF {hi} / {lo} px |")
    lines = [head, "|---|" + "---|" * (len(sweep) + 2)]
    for name, rs in by_scene.items():
        t = {r["max_coc_px"]: r for r in rs}
        a, b = t[sweep[0]], t[sweep[-1]]
        lines.append(f"| {name} | " + " | ".join(f"{t[c]['seconds'] * 1000:.1f} ms" for c in sweep)
                     + f" | {b['seconds'] / a['seconds']:.2f}"
                     + f" | {b['seconds_with_ao'] / a['seconds_with_ao']:.2f} |")
    return "\n".join(lines)


def _bench_max_coc(scene: BenchScene) -> float:
    # never clamp the true blur of the scene: the bench measures accuracy against a real lens
    return max(64.0, math.ceil(scene.max_coc_px * 1.1))


def _lens(scene: BenchScene) -> LensConstants:
    aperture = scene.camera.focal_length_mm * 1e-3 / scene.fstop
    return LensConstants(aperture, scene.camera.f_px, scene.focus_distance, _bench_max_coc(scene))


def time_point(point: Point, scene: BenchScene, repeats: int) -> float:
    return _median_seconds(lambda: run_point(point, scene), repeats)


#: Confidence figures: "guessed" pixels have confidence below CONF_LOW, "sure" ones at least
#: CONF_HIGH (issue 20: the mean AO error on the guessed ones should be at least twice that on
#: the sure ones, and most scored pixels sure).
CONF_LOW = 0.5
CONF_HIGH = 0.9


def interior_mask(mask: np.ndarray, band_fraction: float = 0.05) -> np.ndarray:
    """``mask`` without the outer ``band_fraction`` of the frame (the interior figure)."""
    h, w = mask.shape
    by, bx = max(1, int(round(h * band_fraction))), max(1, int(round(w * band_fraction)))
    out = mask.copy()
    out[:by] = out[-by:] = False
    out[:, :bx] = out[:, -bx:] = False
    return out


def confidence_stats(estimate, truth, confidence, mask) -> dict:
    """Mean absolute AO error on scored pixels of low and of high confidence, and the
    fraction of scored pixels with high confidence (see CONF_LOW, CONF_HIGH)."""
    if confidence is None:
        return {}
    e = np.abs(np.asarray(estimate, np.float64) - np.asarray(truth, np.float64))[mask]
    c = np.asarray(confidence)[mask]
    low, high = e[c < CONF_LOW], e[c >= CONF_HIGH]
    return {"conf_err_low": float(low.mean()) if low.size else None,
            "conf_err_high": float(high.mean()) if high.size else None,
            "conf_n_low": int(low.size), "conf_n_high": int(high.size),
            "conf_high_fraction": float(high.size / max(1, e.size)),
            "conf_abs_err_sum_low": float(low.sum()), "conf_abs_err_sum_high": float(high.sum()),
            "scored_pixels": int(e.size)}


def score_point(point: Point, scene: BenchScene, output: np.ndarray, confidence=None) -> dict:
    if point.effect == "ao":
        mask = ao_score_mask(scene.depth_view)
        stats = error_stats(output, scene.ao_truth, scene.ao_sigma, mask)
        stats["edge_band_ratio"] = band_rmse_ratio(output, scene.ao_truth, mask)
        stats["xpsnr_interior"] = error_stats(output, scene.ao_truth, scene.ao_sigma,
                                              interior_mask(mask))["xpsnr"]
        stats.update(confidence_stats(output, scene.ao_truth, confidence, mask))
        return stats
    return dof_stats(output, scene)


def tone_map(x: np.ndarray) -> np.ndarray:
    """x / (1 + x) (negative values as 0): a PSNR that HDR highlights do not dominate."""
    x = np.maximum(np.asarray(x, np.float64), 0.0)
    return x / (1.0 + x)


def dof_stats(output: np.ndarray, scene: BenchScene, alpha=None) -> dict:
    """DOF scores of an (H, W, 3+) composite against the thin-lens render: the linear metrics,
    ``psnr_tm`` (PSNR after :func:`tone_map` on both images) and, where the scene's film is
    transparent and ``alpha`` (else the output's fourth channel) is given, ``alpha_psnr``."""
    rgb = output[..., :3]
    stats = error_stats(rgb, scene.dof_truth, scene.dof_sigma)
    stats["psnr_tm"] = error_stats(tone_map(rgb), tone_map(scene.dof_truth), 0.0)["psnr"]
    if alpha is None and output.shape[-1] == 4:
        alpha = output[..., 3]
    stats["alpha_psnr"] = (error_stats(alpha, scene.dof_alpha, 0.0)["psnr"]
                           if alpha is not None and scene.dof_alpha is not None else None)
    stats["flip"] = flip_error(rgb, scene.dof_truth)
    return stats


def pareto(rows: list[dict]) -> None:
    """Mark rows on the Pareto front of (time, rmse) per effect and scene."""
    for r in rows:
        r["pareto"] = not any(
            o is not r and o["effect"] == r["effect"] and o["scene"] == r["scene"]
            and o["seconds_per_megapixel"] is not None and r["seconds_per_megapixel"] is not None
            and o["seconds_per_megapixel"] <= r["seconds_per_megapixel"] and o["rmse"] <= r["rmse"]
            and (o["seconds_per_megapixel"] < r["seconds_per_megapixel"] or o["rmse"] < r["rmse"])
            for o in rows)


def run_bench(scene_dirs, *, repeats: int = 5, hd_repeats: int = 1, hd: bool = True,
              progress=None, points=None) -> list[dict]:
    """All method points on all scenes of ``scene_dirs``; one dict per (point, scene).

    ``progress`` is called with a short text after each step (the CLI drives a bar with it).
    """
    points = points or method_points()
    scenes = [(d, n) for d in scene_dirs for n in find_scenes(d)]
    rows = []
    for folder, name in scenes:
        scene = load_scene(folder, name)
        big = upscale(scene, 3) if hd else None
        for point in points:
            if point.effect == "ao" and scene.ao_truth is None:
                continue
            if point.effect == "dof" and scene.dof_truth is None:
                continue
            seconds = time_point(point, scene, repeats)
            conf = None
            if point.effect == "ao":
                out, conf = run_ao_confidence(point, scene)
            else:
                out = dof_output(point, scene)
            row = {"effect": point.effect, "method": point.method, "quality": point.quality,
                   "scene": name, "source": str(folder), "width": scene.camera.width,
                   "height": scene.camera.height, "seconds": seconds,
                   "seconds_per_megapixel": seconds / scene.megapixels,
                   "seconds_1080p": time_point(point, big, hd_repeats) if big is not None else None}
            row.update(score_point(point, scene, out, conf))
            rows.append(row)
            if progress:
                progress(f"{name} {point.effect} {point.method} {point.quality}")
        if scene.blender_defocus is not None and scene.dof_truth is not None:
            row = {"effect": "dof", "method": "blender-defocus", "quality": "-", "scene": name,
                   "source": str(folder), "width": scene.camera.width, "height": scene.camera.height,
                   "seconds": scene.blender_seconds,
                   "seconds_per_megapixel": (scene.blender_seconds / scene.megapixels
                                             if scene.blender_seconds else None),
                   "seconds_1080p": None}
            row.update(dof_stats(scene.blender_defocus, scene, alpha=scene.blender_alpha))
            rows.append(row)
        # the do-nothing baselines: AO = 1 everywhere, pinhole image for DOF
        if scene.ao_truth is not None:
            mask = ao_score_mask(scene.depth_view)
            row = {"effect": "ao", "method": "none", "quality": "-", "scene": name,
                   "source": str(folder), "width": scene.camera.width, "height": scene.camera.height,
                   "seconds": 0.0, "seconds_per_megapixel": 0.0, "seconds_1080p": 0.0}
            row.update(error_stats(np.ones_like(scene.ao_truth), scene.ao_truth, scene.ao_sigma, mask))
            row["xpsnr_interior"] = error_stats(np.ones_like(scene.ao_truth), scene.ao_truth,
                                                scene.ao_sigma, interior_mask(mask))["xpsnr"]
            rows.append(row)
        if scene.dof_truth is not None:
            row = {"effect": "dof", "method": "none", "quality": "-", "scene": name,
                   "source": str(folder), "width": scene.camera.width, "height": scene.camera.height,
                   "seconds": 0.0, "seconds_per_megapixel": 0.0, "seconds_1080p": 0.0}
            row.update(dof_stats(scene.color, scene))
            rows.append(row)
    pareto(rows)
    return rows


CSV_COLUMNS = ["effect", "method", "quality", "scene", "seconds_per_megapixel", "seconds_1080p",
               "seconds", "rmse", "bias", "psnr", "xpsnr", "flip", "edge_band_ratio", "pareto",
               "width", "height", "source", "psnr_tm", "alpha_psnr", "xpsnr_interior",
               "conf_err_low", "conf_err_high", "conf_high_fraction"]


def write_csv(rows, path) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})


def _fmt(v, nd=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else ""
    if isinstance(v, float):
        return f"{v:.{nd}f}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def markdown_table(rows) -> str:
    """The bench table: one line per (effect, method, quality, scene)."""
    head = ("| effect | method | quality | scene | s/MP | s/1080p frame | RMSE | bias | PSNR dB | "
            "xPSNR dB | FLIP | edge/inner | Pareto | interior xPSNR dB | AO conf: err <0.5 / "
            "err >=0.9 / share >=0.9 |")
    lines = [head, "|" + "---|" * 15]
    for r in rows:
        lines.append("| " + " | ".join([
            r["effect"], r["method"], r["quality"], r["scene"], _fmt(r.get("seconds_per_megapixel")),
            _fmt(r.get("seconds_1080p")), _fmt(r.get("rmse"), 4), _fmt(r.get("bias"), 4),
            _fmt(r.get("psnr"), 2), _fmt(r.get("xpsnr"), 2), _fmt(r.get("flip"), 4),
            _fmt(r.get("edge_band_ratio"), 2), _fmt(r.get("pareto")),
            _fmt(r.get("xpsnr_interior"), 2), _conf_cell(r)]) + " |")
    return "\n".join(lines)


def _conf_cell(r) -> str:
    if r.get("conf_high_fraction") is None:
        return "-"
    return (f"{_fmt(r.get('conf_err_low'), 4)} / {_fmt(r.get('conf_err_high'), 4)} / "
            f"{r['conf_high_fraction']:.0%}")


def confidence_summary(rows) -> str:
    """Markdown: per AO point, the confidence figures over all scenes together (pixel-weighted:
    mean abs error on conf < CONF_LOW and on conf >= CONF_HIGH, their ratio, the share of
    scored pixels with conf >= CONF_HIGH) and the worst scene's interior xPSNR."""
    groups = {}
    for r in rows:
        if r["effect"] == "ao" and r.get("scored_pixels"):
            groups.setdefault((r["method"], r["quality"]), []).append(r)
    lines = ["| method | quality | err conf<0.5 | err conf>=0.9 | ratio | share conf>=0.9 | "
             "min interior xPSNR dB |", "|" + "---|" * 7]
    for (method, quality), rs in groups.items():
        n_lo = sum(r["conf_n_low"] for r in rs)
        n_hi = sum(r["conf_n_high"] for r in rs)
        lo = sum(r["conf_abs_err_sum_low"] for r in rs) / n_lo if n_lo else None
        hi = sum(r["conf_abs_err_sum_high"] for r in rs) / n_hi if n_hi else None
        share = n_hi / max(1, sum(r["scored_pixels"] for r in rs))
        ratio = lo / hi if lo is not None and hi else None
        mins = [r["xpsnr_interior"] for r in rs if r.get("xpsnr_interior") is not None]
        lines.append(f"| {method} | {quality} | {_fmt(lo, 4)} | {_fmt(hi, 4)} | {_fmt(ratio, 2)} | "
                     f"{share:.0%} | {_fmt(min(mins) if mins else None, 2)} |")
    return "\n".join(lines)


#: The lens-DOF quality point set beside Blender's Defocus in :func:`dof_scene_table` (the
#: default ``lens_base_coc_px``).
DEFAULT_LENS_QUALITY = "base6"


def dof_scene_table(rows) -> str:
    """Markdown: per scene, PSNR (linear and tone-mapped) of the default lens DOF, Blender's
    Defocus and the pinhole image against the thin-lens render, and the alpha's PSNR where the
    film is transparent."""
    by_scene: dict[str, dict] = {}
    for r in rows:
        if r["effect"] != "dof":
            continue
        key = {"lens": "lens" if r["quality"] == DEFAULT_LENS_QUALITY else None,
               "blender-defocus": "blender", "none": "pinhole"}.get(r["method"])
        if key:
            by_scene.setdefault(r["scene"], {})[key] = r
    cols = (("lens", f"lens {DEFAULT_LENS_QUALITY}"), ("blender", "Blender Defocus"),
            ("pinhole", "pinhole"))
    head = ("| scene | " + " | ".join(f"{t} PSNR dB | {t} tone-mapped dB" for _k, t in cols)
            + " | alpha PSNR dB lens / Blender / pinhole |")
    lines = [head, "|---|" + "---|" * (2 * len(cols) + 1)]
    for name, got in by_scene.items():
        cells = []
        for k, _t in cols:
            r = got.get(k, {})
            cells += [_fmt(r.get("psnr"), 2), _fmt(r.get("psnr_tm"), 2)]
        alpha = " / ".join(_fmt(got.get(k, {}).get("alpha_psnr"), 2) for k, _t in cols)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {alpha} |")
    return "\n".join(lines)


def summary_table(rows) -> str:
    """Mean over scenes per (effect, method, quality): the headline numbers."""
    groups = {}
    for r in rows:
        groups.setdefault((r["effect"], r["method"], r["quality"]), []).append(r)
    lines = ["| effect | method | quality | scenes | mean s/MP | mean s/1080p | mean RMSE | "
             "mean PSNR dB | mean xPSNR dB | min xPSNR dB |", "|" + "---|" * 10]
    for (effect, method, quality), rs in groups.items():
        def mean(k):
            vals = [r[k] for r in rs if r.get(k) is not None]
            return sum(vals) / len(vals) if vals else None
        mins = [r["xpsnr"] for r in rs if r.get("xpsnr") is not None]
        lines.append("| " + " | ".join([effect, method, quality, str(len(rs)), _fmt(mean("seconds_per_megapixel")),
                                        _fmt(mean("seconds_1080p")), _fmt(mean("rmse"), 4),
                                        _fmt(mean("psnr"), 2), _fmt(mean("xpsnr"), 2),
                                        _fmt(min(mins) if mins else None, 2)]) + " |")
    return "\n".join(lines)


def plot(rows, path) -> bool:
    """Error against time per effect (PNG), if matplotlib is installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, effect in zip(axes, ("ao", "dof")):
        sub = [r for r in rows if r["effect"] == effect and r["method"] != "none"
               and r.get("seconds_per_megapixel")]
        for method in sorted({r["method"] for r in sub}):
            pts = {}
            for r in sub:
                if r["method"] == method:
                    pts.setdefault(r["quality"], []).append(r)
            xs = [sum(x["seconds_per_megapixel"] for x in v) / len(v) for v in pts.values()]
            ys = [sum(x["psnr"] for x in v) / len(v) for v in pts.values()]
            order = np.argsort(xs)
            ax.plot(np.array(xs)[order], np.array(ys)[order], "o-", label=method)
            for q, x, y in zip(pts, xs, ys):
                ax.annotate(q, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("seconds per megapixel (2 cores, log)")
        ax.set_ylabel("PSNR vs ground truth, dB (mean over scenes)")
        ax.set_title("AO" if effect == "ao" else "DOF")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# ----------------------------------------------------------------------------- lens character

#: The axial colour of the lens-character figure (red focused 20 % farther than blue: a fast,
#: uncorrected lens at a few metres; at 0.1 the fringes of axial_edges are under a pixel) and
#: the rays per pixel of its ray-cast truth.
AXIAL_BENCH_SHIFT = 0.2
AXIAL_BENCH_RAYS = 256


def axial_truth(cache_dir, *, shift: float = AXIAL_BENCH_SHIFT, dof_rays: int = AXIAL_BENCH_RAYS,
                width: int = 640, height: int = 360) -> dict:
    """The generated axial-colour scene (:data:`ssaopost.measure.scenes.AXIAL_CA_SCENE`) and its
    ray-cast truth with a focus per channel, rendered once into ``cache_dir`` (an .npz)."""
    from . import scenes

    path = Path(cache_dir) / f"axial_edges_{width}x{height}_{dof_rays}rays_shift{shift:g}.npz"
    if not path.exists():
        r, truth = scenes.render_axial_truth(shift=shift, width=width, height=height,
                                             dof_rays=dof_rays)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, pinhole=r.colour_pinhole, depth=r.depth_view, truth=truth,
                 plain_truth=r.colour_dof, f_px=r.camera.f_px,
                 aperture=2.0 * r.aperture_radius, focus=r.focus_distance)
        os.replace(tmp, path)
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def axial_ca_rows(cache_dir, *, repeats: int = 5, shift: float = AXIAL_BENCH_SHIFT,
                  dof_rays: int = AXIAL_BENCH_RAYS) -> list[dict]:
    """Lens-character rows for ``--axial-ca``: tone-mapped PSNR against the ray-cast truth
    (a focus per channel) of the lens DOF without axial colour, with it (the half-resolution
    difference) and the exact per-channel run, and each one's CPU time over the plain lens
    DOF's (interleaved rounds, the fastest of each)."""
    from ..dof.axial_ca import axial_lens_dof, exact_axial_lens_dof

    d = axial_truth(cache_dir, shift=shift, dof_rays=dof_rays)
    lens = LensConstants(float(d["aperture"]), float(d["f_px"]), float(d["focus"]), 64.0)
    coc = coc_px(d["depth"], lens)
    s = DOFSettings(focus_distance=float(d["focus"]), max_coc_px=64.0, axial_ca=shift)
    plain = dataclasses.replace(s, axial_ca=0.0)
    from ..dof.lens import apply_lens_dof

    runs = {"lens DOF, no axial colour": lambda: apply_lens_dof(d["pinhole"], d["depth"], coc, plain),
            f"--axial-ca {shift:g}": lambda: axial_lens_dof(d["pinhole"], d["depth"], coc, s,
                                                            lens.coc_at_infinity_px),
            f"--axial-ca {shift:g}, exact per channel (3 runs)":
                lambda: exact_axial_lens_dof(d["pinhole"], d["depth"], coc, s,
                                             lens.coc_at_infinity_px)}
    outs = {k: f() for k, f in runs.items()}
    best = {k: math.inf for k in runs}
    for _ in range(max(1, repeats)):
        for k, f in runs.items():
            t = time.process_time()
            f()
            best[k] = min(best[k], time.process_time() - t)
    base = best["lens DOF, no axial colour"]
    rows = []
    for k, out in outs.items():
        tm = error_stats(tone_map(out[..., :3]), tone_map(d["truth"]), 0.0)["psnr"]
        rows.append({"feature": "axial colour", "scene": "axial_edges (ray-cast truth)",
                     "variant": k, "psnr_tm": tm, "cost": best[k] / base})
    return rows


def lens_character_table(rows) -> str:
    """Markdown of lens-character rows (feature, scene, variant, tone-mapped PSNR, cost)."""
    lines = ["| feature | scene | variant | PSNR tone-mapped (dB) | CPU time / lens DOF |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['feature']} | {r['scene']} | {r['variant']} | {r['psnr_tm']:.2f} "
                     f"| {r['cost']:.2f}x |")
    return "\n".join(lines)
