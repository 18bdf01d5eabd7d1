"""What the verified write costs: ``write_exr`` wall time, and of it the fsync and the chunk-table
check, for 1920x1080 and 3840x2160 frames of 10 float channels (ZIP), in a folder on the disk.

    python benchmarks/write_safety_cost.py [FOLDER] [--rounds N]

Prints, per size, the fastest round of each figure (wall seconds; the fsync is I/O wait, so CPU
time would not show it). FOLDER defaults to a new folder under the current directory (not /tmp,
which may be a tmpfs where fsync costs nothing).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

import numpy as np

from ssaopost.io import exr


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", nargs="?")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    folder = args.folder or tempfile.mkdtemp(prefix="write-cost-", dir=os.getcwd())
    timings: dict[str, float] = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                timings[name] = timings.get(name, 0.0) + time.perf_counter() - t
        return wrapper

    exr.os.fsync = timed("fsync", os.fsync)
    exr._verify_exr = timed("verify", exr._verify_exr)
    rng = np.random.default_rng(0)
    try:
        for w, h in ((1920, 1080), (3840, 2160)):
            px = rng.random((h, w, 10), dtype=np.float32)
            part = exr.ExrPart(None, px, tuple(f"c{k}" for k in range(10)), ("float",) * 10,
                               full_width=w, full_height=h)
            best: dict[str, float] = {}
            for _ in range(args.rounds):
                timings.clear()
                t = time.perf_counter()
                exr.write_exr(os.path.join(folder, "f.exr"), [part], overwrite=True)
                timings["write_exr"] = time.perf_counter() - t
                for k, v in timings.items():
                    best[k] = min(best.get(k, np.inf), v)
            size = os.path.getsize(os.path.join(folder, "f.exr")) / 1e6
            print(f"{w}x{h} ({size:.0f} MB): " + ", ".join(f"{k} {v:.3f} s" for k, v in best.items()))
    finally:
        if not args.folder:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
