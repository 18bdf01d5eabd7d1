"""Helpers shared by the benchmark scripts (each runs as ``python benchmarks/<script>.py``, so
this folder is on ``sys.path``)."""

from __future__ import annotations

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
