"""Outputs of this checkout against another one: the largest absolute difference per scene and
output, failing above a tolerance (a refactor must leave every output unchanged).

    python benchmarks/check_outputs.py --other ../ssaopost-base [SCENE_DIR] [--tol 1e-6]
    python benchmarks/check_outputs.py --save DIR [SCENE_DIR]      # in one checkout's venv
    python benchmarks/check_outputs.py --compare DIR [SCENE_DIR]   # in the other's

Scenes: every scene of SCENE_DIR (default ``../shared/refscenes`` beside the repository; left
out with a message when absent) and the generated ray-cast scenes of :mod:`ssaopost.measure.scenes`
(rendered once at ``--gen-size`` into ``--gen-dir``, default a folder beside the saved outputs,
so both sides read the same files). Per scene the outputs are: the default AO
(``ssaopost.ao.dispatch.compute_ao``), the default GTAO's confidence and bent normals, every AO and
DOF point of ``ssaopost bench`` (:func:`ssaopost.measure.bench.method_points`: each method at each of
its quality levels; DOF with the scene's lens, colour and alpha) and the whole frame through
``ssaopost.frames.pipeline.process_file`` with AO and the lens DOF on (the written composite).

``--other`` runs ``--save`` once per checkout (the same Python, ``PYTHONPATH`` set to the
checkout, so each imports its own ``ssaopost``) and compares the two. Exit status 1 when any
difference exceeds ``--tol`` (or an output is missing on one side or changes shape).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import default_refscenes

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GEN_SIZE = "320x180"


def _module(new: str, old: str):
    """A module of the ssaopost being checked, in either package layout (the subpackages, or
    the flat modules before them), so a checkout compares against one from before the move."""
    import importlib

    try:
        return importlib.import_module(new)
    except ModuleNotFoundError:
        return importlib.import_module(old)


def _generate(folder: Path, size: str) -> Path:
    scenes = _module("ssaopost.measure.scenes", "ssaopost.scenes")

    w, h = (int(v) for v in size.lower().split("x"))
    folder.mkdir(parents=True, exist_ok=True)
    for name in scenes.SCENES:
        if not (folder / f"{name}.json").exists():
            # few rays: the two sides read the same files, so only the inputs matter
            scenes.write_scene(scenes.render_scene(name, w, h, ao_rays=16, dof_rays=16, aa_rays=4,
                                                   measure_noise=False), folder)
    return folder


def _outputs(folder: Path, name: str, work: Path) -> dict[str, np.ndarray]:
    """Every output of one scene, by name."""
    from ssaopost.settings import AOSettings, DOFSettings, OutputSettings, Settings

    bench = _module("ssaopost.measure.bench", "ssaopost.bench")
    read_exr = _module("ssaopost.io.exr", "ssaopost.exr").read_exr
    compute_gtao = _module("ssaopost.ao.gtao", "ssaopost.gtao").compute_gtao
    process_file = _module("ssaopost.frames.pipeline", "ssaopost.pipeline").process_file
    compute_ao = _module("ssaopost.ao.dispatch", "ssaopost.ssao").compute_ao

    sc = bench.load_scene(folder, name)
    out = {}
    ao_s = AOSettings(radius=sc.ao_radius)
    out["ao_default"] = compute_ao(sc.depth_view, sc.normal_view, sc.camera, ao_s).ao
    res = compute_gtao(sc.depth_view, sc.normal_view, sc.camera,
                       dataclasses.replace(ao_s, bent_normals=True), sc.ao_radius,
                       confidence=True)
    out["gtao_conf_ao"] = res.ao
    out["gtao_confidence"] = res.confidence
    out["gtao_bent"] = res.bent_normals
    for p in bench.method_points():
        key = f"{p.effect}_{p.method}_{p.quality}"
        if p.effect == "ao":
            out[key] = bench.run_point(p, sc)
        else:
            out[key] = bench.dof_output(p, sc)
    settings = Settings(ao=ao_s,
                        dof=DOFSettings(fstop=sc.fstop, focus_distance=sc.focus_distance,
                                        blades=sc.blades,
                                        blade_rotation_deg=sc.blade_rotation_deg),
                        output=OutputSettings(overwrite=True, flatten=True))
    target = work / f"{name}_composite.exr"
    try:
        process_file(folder / f"{name}_pinhole.exr", target, settings)
        part = read_exr(target).parts[0]
        out["composite"] = np.stack([part.channel(c) for c in part.channel_names], axis=-1)
    except Exception as exc:        # reported as a missing output on this side
        print(f"{name}: composite not made ({type(exc).__name__}: {exc})", file=sys.stderr)
    return {k: np.asarray(v) for k, v in out.items() if v is not None}


def _scene_list(scene_dir: Path | None, gen_dir: Path, gen_size: str) -> list[tuple[Path, str]]:
    bench = _module("ssaopost.measure.bench", "ssaopost.bench")

    folders = []
    if scene_dir is not None and scene_dir.is_dir():
        folders.append(scene_dir)
    else:
        print(f"no reference scenes at {scene_dir}: generated scenes only", file=sys.stderr)
    folders.append(_generate(gen_dir, gen_size))
    return [(f, n) for f in folders for n in bench.find_scenes(f)]


def save(out_dir: Path, scene_dir: Path | None, gen_dir: Path, gen_size: str) -> None:
    """Write ``<tag>.npz`` per scene into out_dir (tag: folder name + scene name)."""
    import ssaopost

    out_dir.mkdir(parents=True, exist_ok=True)
    print(f"ssaopost from {Path(ssaopost.__file__).parent}", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="check-outputs-") as work:
        for folder, name in _scene_list(scene_dir, gen_dir, gen_size):
            arrays = _outputs(folder, name, Path(work))
            np.savez(out_dir / f"{folder.name}__{name}.npz", **arrays)


def compare(a_dir: Path, b_dir: Path, tol: float) -> int:
    """Print the largest difference per scene and output; 1 if any exceeds tol."""
    files = sorted({p.name for p in a_dir.glob("*.npz")} | {p.name for p in b_dir.glob("*.npz")})
    bad = 0
    worst = 0.0
    print(f"max |A - B| per scene and output (A = {a_dir}, B = {b_dir}; tolerance {tol:g})\n")
    for fname in files:
        scene = fname[:-4].replace("__", "/")
        if not (a_dir / fname).exists() or not (b_dir / fname).exists():
            print(f"{scene}: missing on one side")
            bad += 1
            continue
        a, b = np.load(a_dir / fname), np.load(b_dir / fname)
        cells = []
        for key in sorted(set(a.files) | set(b.files)):
            if key not in a.files or key not in b.files:
                cells.append(f"{key}=MISSING")
                bad += 1
                continue
            x, y = a[key], b[key]
            if x.shape != y.shape:
                cells.append(f"{key}=SHAPE {x.shape} vs {y.shape}")
                bad += 1
                continue
            same_nan = np.array_equal(np.isnan(x), np.isnan(y))
            d = np.abs(x.astype(np.float64) - y.astype(np.float64))
            d = d[np.isfinite(d)]
            m = float(d.max()) if d.size else 0.0
            if not same_nan or m > tol:
                bad += 1
            worst = max(worst, m)
            cells.append(f"{key}={m:.2g}" + ("" if same_nan else " (NaN differ)"))
        print(f"{scene}: " + ", ".join(cells))
    print(f"\nlargest difference {worst:.3g}; {bad} output(s) over {tol:g} or missing")
    return 1 if bad else 0


def _save_in(checkout: Path, out_dir: Path, args) -> None:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--save", str(out_dir),
           "--gen-dir", str(args.gen_dir), "--gen-size", args.gen_size]
    if args.scene_dir is not None:
        cmd.append(str(args.scene_dir))
    subprocess.run(cmd, cwd=checkout, env=env, check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", type=Path, default=default_refscenes())
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--other", type=Path, help="the other checkout (B); A is this one")
    mode.add_argument("--save", type=Path, help="write this checkout's outputs into DIR")
    mode.add_argument("--compare", type=Path, help="compare this checkout with saved DIR")
    ap.add_argument("--gen-dir", type=Path, default=None,
                    help="folder of the generated scenes (rendered there when missing)")
    ap.add_argument("--gen-size", default=GEN_SIZE, help=f"generated scenes' WxH ({GEN_SIZE})")
    ap.add_argument("--tol", type=float, default=1e-6)
    args = ap.parse_args(argv)
    if args.save is not None:
        save(args.save, args.scene_dir, args.gen_dir or args.save.parent / "gen-scenes",
             args.gen_size)
        return 0
    with tempfile.TemporaryDirectory(prefix="check-outputs-") as tmp:
        tmp = Path(tmp)
        if args.compare is not None:
            args.gen_dir = args.gen_dir or args.compare.parent / "gen-scenes"
            save(tmp / "A", args.scene_dir, args.gen_dir, args.gen_size)
            return compare(tmp / "A", args.compare, args.tol)
        args.gen_dir = args.gen_dir or tmp / "gen-scenes"
        _save_in(ROOT, tmp / "A", args)
        _save_in(args.other.resolve(), tmp / "B", args)
        return compare(tmp / "A", tmp / "B", args.tol)


if __name__ == "__main__":
    sys.exit(main())
