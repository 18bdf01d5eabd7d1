"""The generic image passes (``_kernels.image``) and GTAO's pyramid gather against plain numpy
references, on 1 and 2 threads (rows in bands: the conftest lets every launch run banded)."""

from __future__ import annotations

import numpy as np
import pytest

from ssaopost._kernels._jit import threads
from ssaopost._kernels.gtao import _gather_depth_thick
from ssaopost._kernels.image import put_channels, take_channels, zero_nonfinite


@pytest.mark.parametrize("n_threads", [1, 2])
def test_take_and_put_channels_match_numpy_indexing(n_threads):
    rng = np.random.default_rng(1)
    src = rng.normal(size=(37, 23, 7)).astype(np.float32)
    index = np.array([4, 0, 6], np.int64)
    got = np.empty((37, 23, 3), np.float32)
    with threads(n_threads):
        take_channels(src, index, got)
    np.testing.assert_array_equal(got, src[:, :, index])

    dst = src.copy()
    values = rng.normal(size=(37, 23, 3)).astype(np.float32)
    want = src.copy()
    want[:, :, index] = values
    with threads(n_threads):
        put_channels(dst, index, values)
    np.testing.assert_array_equal(dst, want)


@pytest.mark.parametrize("n_threads", [1, 2])
def test_zero_nonfinite_zeroes_and_counts_pixels(n_threads):
    rng = np.random.default_rng(2)
    arr = rng.normal(size=(29, 31, 4)).astype(np.float32) * 1e30
    arr[3, 4, 0] = np.nan
    arr[3, 4, 2] = np.inf          # the same pixel twice: counted once
    arr[10, 0, 3] = -np.inf
    arr[28, 30, 1] = np.nan
    arr[5, 5, :] = np.float32(3.0e38)   # huge but finite: kept
    want = np.where(np.isfinite(arr), arr, 0.0).astype(np.float32)
    want_rows = (~np.isfinite(arr)).any(axis=2).sum(axis=1)
    rows = np.full(29, -1, np.int64)
    with threads(n_threads):
        zero_nonfinite(arr, rows)
    np.testing.assert_array_equal(arr, want)
    np.testing.assert_array_equal(rows, want_rows)
    assert rows.sum() == 3


@pytest.mark.parametrize("n_threads", [1, 2])
def test_gather_depth_thick_matches_fancy_indexing(n_threads):
    rng = np.random.default_rng(3)
    h, w = 17, 19
    depth_thick = rng.uniform(0.1, 9.0, size=(h, w, 2)).astype(np.float32)
    idx = rng.integers(-1, h * w, size=5000).astype(np.int32)   # -1: an all-sky entry
    sky = idx < 0
    j = np.maximum(idx, 0)
    want = np.empty((idx.size, 4), np.float32)
    want[:, :2] = depth_thick.reshape(-1, 2)[j]
    want[:, 2] = j % w      # column and row of the entry's pixel
    want[:, 3] = j // w
    want[sky] = [np.inf, 0.0, -1.0, -1.0]
    got = np.empty((idx.size, 4), np.float32)
    with threads(n_threads):
        _gather_depth_thick(idx, depth_thick.reshape(-1, 2), w, got)
    np.testing.assert_array_equal(got, want)
    assert np.any(sky) and np.all(got[sky, 0] == np.inf)
