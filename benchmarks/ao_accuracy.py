"""Default GTAO against the Cycles AO pass on the reference scenes (issue 20).

    python benchmarks/ao_accuracy.py [SCENE_DIR] [--png docs/ao_worst_scene.png]
                                     [--base PATH_TO_AN_OLDER_CHECKOUT] [--rounds N]

Per scene: xPSNR over the scored pixels of the whole frame and of the interior (outer 5 % band
left out), the mean absolute AO error on pixels of confidence < 0.5 and >= 0.9 and the share of
scored pixels with confidence >= 0.9 (scoring as ``ssaopost bench``: ``ssaopost.measure.bench``). With
``--png`` the worst scene's error map is written beside its Cycles AO pass and our AO. With
``--base`` the same default AO of another checkout (its ``ssaopost`` package, loaded under
another name) is scored too, and CPU time (``time.process_time``) of the two is compared in
interleaved rounds on every scene (the fastest round of each). Timed in one process, two identical
checkouts read up to 1.2x apart on two kernel threads (cause not found): for the cost use
``benchmarks/ao_cpu_ab.py``, which times each checkout in processes of its own. SCENE_DIR defaults to
``../shared/refscenes`` next to the repository (see ``_common.default_refscenes``).
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

from _common import default_refscenes

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ssaopost.measure.bench import (  # noqa: E402
    ao_score_mask,
    confidence_stats,
    error_stats,
    find_scenes,
    interior_mask,
    load_scene,
)


def _load_base(path: str):
    """The ``gtao`` and ``settings`` modules of another checkout's ssaopost, as ``ssaobase``."""
    tmp = Path(tempfile.mkdtemp(prefix="ssaobase-"))
    shutil.copytree(Path(path) / "ssaopost", tmp / "ssaobase",
                    ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, str(tmp))
    layout = "ssaobase.ao.gtao" if (tmp / "ssaobase" / "ao").is_dir() else "ssaobase.gtao"
    return importlib.import_module(layout), importlib.import_module("ssaobase.settings")


def _run(gtao, settings_mod, scene, confidence=False):
    s = settings_mod.AOSettings(radius=scene.ao_radius)
    kw = {"confidence": True} if confidence else {}
    return gtao.compute_gtao(scene.depth_view, scene.normal_view, scene.camera, s,
                             scene.ao_radius, **kw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", default=str(default_refscenes()))
    ap.add_argument("--png", help="write the worst scene's error map here")
    ap.add_argument("--base", help="an older checkout to compare with (accuracy and CPU time)")
    ap.add_argument("--rounds", type=int, default=7, help="timing rounds (with --base)")
    args = ap.parse_args(argv)
    import ssaopost.ao.gtao as new_gtao
    import ssaopost.settings as new_settings

    base = _load_base(args.base) if args.base else None
    names = find_scenes(args.scene_dir)
    if not names:
        print(f"no scenes in {args.scene_dir}", file=sys.stderr)
        return 1
    scenes = [load_scene(args.scene_dir, n) for n in names]
    head = "| scene | whole xPSNR dB | interior xPSNR dB |"
    if base:
        head += " before: whole / interior |"
    head += " err conf<0.5 | err conf>=0.9 | share conf>=0.9 |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    worst = None
    tot = {"lo": 0.0, "nlo": 0, "hi": 0.0, "nhi": 0, "n": 0}
    whole, inner, before = [], [], []
    for sc in scenes:
        res = _run(new_gtao, new_settings, sc, confidence=True)
        mask = ao_score_mask(sc.depth_view)
        a = error_stats(res.ao, sc.ao_truth, sc.ao_sigma, mask)["xpsnr"]
        b = error_stats(res.ao, sc.ao_truth, sc.ao_sigma, interior_mask(mask))["xpsnr"]
        cs = confidence_stats(res.ao, sc.ao_truth, res.confidence, mask)
        tot["lo"] += cs["conf_abs_err_sum_low"]
        tot["nlo"] += cs["conf_n_low"]
        tot["hi"] += cs["conf_abs_err_sum_high"]
        tot["nhi"] += cs["conf_n_high"]
        tot["n"] += cs["scored_pixels"]
        whole.append(a)
        inner.append(b)
        row = f"| {sc.name} | {a:.2f} | {b:.2f} |"
        if base:
            old = _run(*base, sc).ao
            oa = error_stats(old, sc.ao_truth, sc.ao_sigma, mask)["xpsnr"]
            ob = error_stats(old, sc.ao_truth, sc.ao_sigma, interior_mask(mask))["xpsnr"]
            before.append((oa, ob))
            row += f" {oa:.2f} / {ob:.2f} |"
        lo = cs["conf_err_low"]
        row += (f" {'-' if lo is None else f'{lo:.4f}'} | {cs['conf_err_high']:.4f} | "
                f"{cs['conf_high_fraction']:.0%} |")
        print(row)
        if worst is None or a < worst[0]:
            worst = (a, sc, res)
    lo = tot["lo"] / max(1, tot["nlo"])
    hi = tot["hi"] / max(1, tot["nhi"])
    print(f"\nmean whole {np.mean(whole):.2f} dB, interior {np.mean(inner):.2f} dB"
          + (f" (before {np.mean([x[0] for x in before]):.2f} / "
             f"{np.mean([x[1] for x in before]):.2f})" if before else ""))
    print(f"all scenes: mean abs error conf<0.5 {lo:.4f}, conf>=0.9 {hi:.4f} (ratio "
          f"{lo / hi:.2f}); share of scored pixels with conf>=0.9 {tot['nhi'] / tot['n']:.0%}")
    if args.png:
        _png(args.png, *worst)
        print(f"wrote {args.png} ({worst[1].name}, the worst scene)")
    if base:
        _timing(scenes, base, (new_gtao, new_settings), args.rounds)
    return 0


def _timing(scenes, base, new, rounds):
    """CPU seconds of the default AO over every scene per round, interleaved; fastest round."""
    for mod in (base, new):           # JIT warm-up and caches
        for sc in scenes:
            _run(*mod, sc)
    tb, tn = [], []
    for _ in range(rounds):
        t = time.process_time()
        for sc in scenes:
            _run(*base, sc)
        tb.append(time.process_time() - t)
        t = time.process_time()
        for sc in scenes:
            _run(*new, sc)
        tn.append(time.process_time() - t)
    ratios = np.array(tn) / np.array(tb)
    print(f"CPU time of the default AO over {len(scenes)} scenes, {rounds} interleaved rounds: "
          f"before {min(tb):.3f} s, now {min(tn):.3f} s (fastest rounds, ratio "
          f"{min(tn) / min(tb):.3f}; median per-round ratio {np.median(ratios):.3f})")


def _png(path, score, scene, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mask = ao_score_mask(scene.depth_view)
    err = np.where(mask, res.ao - scene.ao_truth, np.nan)
    fig, ax = plt.subplots(2, 2, figsize=(12, 7.2))
    panels = [(scene.ao_truth, "Cycles AO pass", "gray", 0, 1),
              (res.ao, "ssaopost GTAO (default)", "gray", 0, 1),
              (err, f"ours - Cycles (scored pixels; {score:.2f} dB xPSNR)", "RdBu_r", -0.3, 0.3),
              (res.confidence, "confidence (AO.conf)", "viridis", 0, 1)]
    for a, (img, title, cmap, lo, hi) in zip(ax.ravel(), panels):
        im = a.imshow(img, cmap=cmap, vmin=lo, vmax=hi)
        a.set_title(title, fontsize=10)
        a.axis("off")
        fig.colorbar(im, ax=a, fraction=0.03)
    fig.suptitle(f"{scene.name}: the worst reference scene", fontsize=11)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=60)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
