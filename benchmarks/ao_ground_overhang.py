"""Where the default GTAO's error on ``organic``'s bump-mapped ground comes from, and three
slab-shape variants measured on every scene (issue 20; docs/ao-accuracy.md, "Not reached").

    python benchmarks/ao_ground_overhang.py [--code CHECKOUT] [SCENE_DIR ...]

``--code`` runs another checkout's ``ssaopost`` (docs/ao-accuracy.md's figures: ``59808c1``,
before the join rule, and this one).

Part 1 (needs ``organic`` in the first SCENE_DIR, default ``../shared/refscenes``): the ground
(pixels within 1 % of their depth of the frame's first bounding plane) against the rest: bias,
RMSE, share of the interior's squared error, how much of it is low-frequency (a 9x9 box mean of
the error) and how it varies with the bump normal's deviation from the plane; the too-dark
and too-bright ground pixels with their mean confidence; the same AO with the ground's normals
replaced by the plane's normal, and with every normal rebuilt from depth.

Part 2 (every scene of every SCENE_DIR): whole / interior xPSNR of the default against
  - ``overhang k``: the slab of a sample within R above a bounding plane whose normal faces down
    onto it (cosine c) keeps 1 - (1 - k) c of its depth (a chin, an ear, a sphere's underside:
    the assumed open space below an overhang);
  - ``clip``: every slab is cut where its view ray crosses a bounding plane below its sample;
  - ``thickness t``: ``AOSettings.thickness`` t instead of the default 0.75.
The variants patch the slab map after ``_kernels.gtao.thickness_map`` (numpy, in this process
only); nothing in the package is changed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_ARGS = sys.argv[1:]
if _ARGS[:1] == ["--code"] and len(_ARGS) > 1:
    sys.path.insert(0, str(Path(_ARGS[1]).resolve()))
    _ARGS = _ARGS[2:]
else:
    sys.path.insert(0, str(ROOT))

try:                                    # the subpackage layout, else the flat one before it
    from ssaopost.ao import gtao  # noqa: E402
    from ssaopost.measure.bench import (ao_score_mask, error_stats, find_scenes,  # noqa: E402
                                        interior_mask, load_scene)
except ImportError:
    from ssaopost import gtao  # noqa: E402
    from ssaopost.bench import (ao_score_mask, error_stats, find_scenes,  # noqa: E402
                                interior_mask, load_scene)
from ssaopost.settings import AOSettings  # noqa: E402

_ORIG_THICKNESS_MAP = gtao._k.thickness_map
_VARIANT = {"mode": None, "keep": 1.0, "radius": 1.0}


class _Cam:
    def __init__(self, f_px, cx, cy):
        self.f_px, self.cx, self.cy = f_px, cx, cy


def _positions(depth, f_px, cx, cy):
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    return np.stack(((xs + 0.5 - cx) / f_px * z, -(ys + 0.5 - cy) / f_px * z, -z), axis=-1)


def _patched_thickness_map(depth, normals, f_px, cx, cy, thickness_world, curv_scale, out):
    _ORIG_THICKNESS_MAP(depth, normals, f_px, cx, cy, thickness_world, curv_scale, out)
    mode = _VARIANT["mode"]
    if mode is None:
        return
    planes = gtao.bounding_planes(depth, normals, _Cam(f_px, cx, cy))
    if planes.shape[0] == 0:
        return
    with np.errstate(invalid="ignore", divide="ignore"):
        p = _positions(depth, f_px, cx, cy)
        z = depth.astype(np.float64)
        geo = np.isfinite(z)
        th = out[..., 1].astype(np.float64)
        if mode == "overhang":
            c_best = np.zeros_like(z)
            for a, b, c, d in planes:
                hgt = p[..., 0] * a + p[..., 1] * b + p[..., 2] * c + d
                near = geo & (hgt > gtao.BOUNDING_PLANE_TOL_REL * z) & (hgt < _VARIANT["radius"])
                cos = -(normals[..., 0] * a + normals[..., 1] * b + normals[..., 2] * c)
                c_best = np.where(near, np.maximum(c_best, cos), c_best)
            c_best = np.clip(c_best, 0.0, 1.0)
            th = th * (1.0 - (1.0 - _VARIANT["keep"]) * c_best)
        elif mode in ("clip", "descend"):
            k = 1.0 if mode == "clip" else _VARIANT["keep"]
            for a, b, c, d in planes:
                hgt = p[..., 0] * a + p[..., 1] * b + p[..., 2] * c + d
                rate = (p[..., 0] * a + p[..., 1] * b + p[..., 2] * c) / z
                cut = geo & (hgt > gtao.BOUNDING_PLANE_TOL_REL * z) & (rate < 0.0)
                th = np.where(cut, np.minimum(th, k * hgt / np.where(cut, -rate, 1.0)), th)
        out[..., 1] = np.where(geo, th, out[..., 1]).astype(np.float32)


gtao._k.thickness_map = _patched_thickness_map


def _ao(scene, thickness=None, normals="given"):
    kw = {} if thickness is None else {"thickness": thickness}
    s = AOSettings(radius=scene.ao_radius, **kw)
    nv = scene.normal_view if isinstance(normals, str) else normals
    return gtao.compute_gtao(scene.depth_view, nv, scene.camera, s, scene.ao_radius).ao


def _box(a, r):
    k = np.ones(2 * r + 1) / (2 * r + 1)
    a = np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 0, a)
    return np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 1, a)


def part1(folder):
    sc = load_scene(folder, "organic")
    m = ao_score_mask(sc.depth_view)
    mi = interior_mask(m)
    s = AOSettings(radius=sc.ao_radius)
    res = gtao.compute_gtao(sc.depth_view, sc.normal_view, sc.camera, s, sc.ao_radius,
                            confidence=True)
    ao, truth, conf = res.ao, sc.ao_truth, res.confidence
    depth = np.ascontiguousarray(sc.depth_view, np.float32)
    nrm = gtao._normals(depth, sc.normal_view, sc.camera)
    plane = gtao.bounding_planes(depth, nrm, sc.camera)[0]
    p = _positions(depth, sc.camera.f_px, sc.camera.cx, sc.camera.cy)
    with np.errstate(invalid="ignore"):
        ground = np.isfinite(depth) & (np.abs(p @ plane[:3] + plane[3]) < 0.01 * depth)
    e = ao - truth
    sse = (e[mi] ** 2).sum()
    print(f"organic: whole {error_stats(ao, truth, sc.ao_sigma, m)['xpsnr']:.2f} dB, interior "
          f"{error_stats(ao, truth, sc.ao_sigma, mi)['xpsnr']:.2f} dB; first bounding plane "
          f"{np.round(plane, 3).tolist()}")
    for name, sel in (("ground", ground & mi), ("objects", ~ground & mi)):
        print(f"  {name}: {sel.sum()} px, bias {e[sel].mean():+.4f}, RMSE "
              f"{np.sqrt((e[sel] ** 2).mean()):.4f}, share of interior SSE "
              f"{(e[sel] ** 2).sum() / sse:.2f}")
    eg = np.where(ground, e, 0.0)
    wgt = _box(ground.astype(float), 4)
    low = _box(eg, 4) / np.maximum(wgt, 1e-6)
    sel = ground & mi & (wgt > 0.9)
    print(f"  ground MSE {(eg[sel] ** 2).mean():.5f}: low-frequency (9x9 mean) "
          f"{(low[sel] ** 2).mean():.5f}, the rest {((eg - low)[sel] ** 2).mean():.5f} "
          f"(reference noise sigma^2 {sc.ao_sigma ** 2:.5f})")
    ang = np.degrees(np.arccos(np.clip(nrm @ plane[:3].astype(np.float32), -1, 1)))
    for lo, hi in ((0, 5), (5, 10), (10, 90)):
        s_ = ground & mi & (ang >= lo) & (ang < hi)
        print(f"  ground, bump normal {lo}-{hi} deg off the plane: {s_.sum()} px, truth "
              f"{truth[s_].mean():.3f}, ours {ao[s_].mean():.3f}, bias {e[s_].mean():+.4f}")
    for name, s_ in (("truth > 0.9", ground & mi & (truth > 0.9)),
                     ("too dark (e < -0.05)", ground & mi & (e < -0.05)),
                     ("too bright (e > 0.05)", ground & mi & (e > 0.05))):
        print(f"  ground {name}: {s_.sum()} px, mean error {e[s_].mean():+.3f}, share of "
              f"interior SSE {(e[s_] ** 2).sum() / sse:.2f}, mean conf {conf[s_].mean():.2f}")
    flat = nrm.copy()
    flat[ground] = plane[:3].astype(np.float32)
    for name, nv in (("ground normals = the plane's", flat), ("every normal from depth", None)):
        a = _ao(sc, normals=nv)
        print(f"  {name}: whole {error_stats(a, truth, sc.ao_sigma, m)['xpsnr']:.2f}, interior "
              f"{error_stats(a, truth, sc.ao_sigma, mi)['xpsnr']:.2f} dB")


VARIANTS = [("default", None, 1.0, None), ("overhang 0.5", "overhang", 0.5, None),
            ("overhang 0.25", "overhang", 0.25, None), ("overhang 0", "overhang", 0.0, None),
            ("clip", "clip", 1.0, None), ("descend 0.5", "descend", 0.5, None),
            ("descend 0.25", "descend", 0.25, None), ("thickness 0.5", None, 1.0, 0.5),
            ("thickness 0.6", None, 1.0, 0.6), ("thickness 1.0", None, 1.0, 1.0)]


def part2(folders):
    scenes = [(load_scene(f, n)) for f in folders for n in find_scenes(f)]
    masks = [ao_score_mask(s.depth_view) for s in scenes]
    print("\n| variant | mean whole / interior | " + " | ".join(s.name for s in scenes) + " |")
    print("|---" * (len(scenes) + 2) + "|")
    for label, mode, keep, th in VARIANTS:
        _VARIANT["mode"], _VARIANT["keep"] = mode, keep
        cells = []
        for sc, m in zip(scenes, masks):
            _VARIANT["radius"] = sc.ao_radius
            a = _ao(sc, thickness=th)
            cells.append((error_stats(a, sc.ao_truth, sc.ao_sigma, m)["xpsnr"],
                          error_stats(a, sc.ao_truth, sc.ao_sigma, interior_mask(m))["xpsnr"]))
        mw, mi = np.mean([c[0] for c in cells]), np.mean([c[1] for c in cells])
        print(f"| {label} | {mw:.2f} / {mi:.2f} | "
              + " | ".join(f"{w:.2f} / {i:.2f}" for w, i in cells) + " |", flush=True)
    _VARIANT["mode"] = None


def main(argv=None) -> int:
    args = _ARGS if argv is None else argv
    if not args:    # ../shared/refscenes beside the repository or beside its parent folder
        ups = [u / "shared" / "refscenes" for u in (ROOT.parent, ROOT.parent.parent)]
        args = [str(next((u for u in ups if u.is_dir()), ups[0]))]
    folders = args
    if "organic" in find_scenes(folders[0]):
        part1(folders[0])
    part2(folders)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
