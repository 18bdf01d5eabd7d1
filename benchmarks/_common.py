"""Helpers shared by the benchmark scripts (each runs as ``python benchmarks/<script>.py``, so
this folder is on ``sys.path``)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def default_refscenes() -> Path:
    """``../shared/refscenes`` beside the repository (or beside its parent folder, for a
    worktree one level further down)."""
    for up in (ROOT.parent, ROOT.parent.parent):
        if (up / "shared" / "refscenes").is_dir():
            return up / "shared" / "refscenes"
    return ROOT.parent / "shared" / "refscenes"


def run_worker(checkout: Path, code: str, args, threads: int) -> dict:
    """Run ``code`` (with ``args`` as sys.argv[1:]) in a fresh interpreter that imports
    ``checkout``'s ssaopost, its kernels on ``threads`` threads; its last stdout line, as JSON."""
    env = dict(os.environ, PYTHONPATH=str(checkout), NUMBA_NUM_THREADS=str(threads))
    res = subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=checkout, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def ab_parser(doc: str, *, rounds: int = 3, repeats: int = 3, threads: bool = True):
    """The A/B scripts' arguments: SCENE_DIR (default :func:`default_refscenes`), ``--other``
    (the checkout B; A is this one), ``--rounds``, ``--repeats`` and ``--threads``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", default=str(default_refscenes()))
    ap.add_argument("--other", required=True, help="the other checkout (B)")
    ap.add_argument("--rounds", type=int, default=rounds)
    ap.add_argument("--repeats", type=int, default=repeats)
    if threads:
        ap.add_argument("--threads", type=int, default=1,
                        help="kernel threads of the workers (1: the CPU time is the work alone)")
    return ap


def parse_ab(ap, argv=None):
    """Parsed arguments of :func:`ab_parser`, with SCENE_DIR checked."""
    args = ap.parse_args(argv)
    if not Path(args.scene_dir).is_dir():
        ap.error(f"no scene folder {args.scene_dir}: give SCENE_DIR")
    return args


def _keep_fastest(best: dict, got: dict) -> None:
    for key, value in got.items():
        if isinstance(value, dict):
            _keep_fastest(best.setdefault(key, {}), value)
        else:
            best[key] = min(best.get(key, float("inf")), value)


def ab_fastest(code: str, other, rounds: int, args, threads: int):
    """Run worker ``code`` (see :func:`run_worker`) for this checkout (A) and ``other`` (B),
    one process each per round, in alternating order (A B, B A, ...); per key of the workers'
    JSON (nested dicts per inner key) the fastest time of all rounds. Returns (sides, best),
    each a dict with keys "A" and "B"."""
    sides = {"A": ROOT, "B": Path(other).resolve()}
    best: dict[str, dict] = {"A": {}, "B": {}}
    for r in range(rounds):
        for side in (("A", "B") if r % 2 == 0 else ("B", "A")):
            _keep_fastest(best[side], run_worker(sides[side], code, args, threads))
    return sides, best


def print_ab_table(best: dict, label: str, total: str | None = None) -> None:
    """A markdown table of A and B ms per key and A / B, with a line of the totals when
    ``total`` names it."""
    print(f"| {label} | A ms | B ms | A / B |\n|---|---|---|---|")
    ta = tb = 0.0
    for name in best["A"]:
        a, b = best["A"][name] * 1e3, best["B"].get(name, float("nan")) * 1e3
        ta, tb = ta + a, tb + b
        print(f"| {name} | {a:.1f} | {b:.1f} | {a / b:.3f} |")
    if total:
        print(f"| {total} | {ta:.1f} | {tb:.1f} | {ta / tb:.3f} |")
