"""The row-parallel launcher of ssaopost._kernels._jit: bands cover every row once, results do
not depend on the thread count, errors propagate, the thread setting is per calling thread."""

import threading

import numba
import numpy as np
import pytest

from ssaopost._kernels._jit import (
    borrowed,
    get_num_threads,
    inline_kernel,
    kernel,
    launch_rows,
    row_parallel,
    rows_of,
    run_tasks,
    threads,
)


@row_parallel(rows_of(0, 0))
def _mark_rows(y0, y1, out):
    for y in range(y0, y1):
        for x in range(out.shape[1]):
            out[y, x] += y * 1000 + x


def _expected(h, w):
    return (np.arange(h)[:, None] * 1000 + np.arange(w)[None, :]).astype(np.float64)


@pytest.mark.parametrize("h", [0, 1, 2, 3, 7, 64, 1001])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_every_row_exactly_once(h, n):
    out = np.zeros((h, 5))
    with threads(n):
        _mark_rows(out)
    np.testing.assert_array_equal(out, _expected(h, 5))


def test_a_band_error_reaches_the_caller():
    def bad(y0, y1, out):
        if y0 <= 5 < y1:
            raise ValueError("band failed")
    with threads(2), pytest.raises(ValueError, match="band failed"):
        launch_rows(bad, 40, (None,))


def test_thread_setting_is_per_calling_thread_and_restored():
    base = get_num_threads()
    seen = {}

    def other():
        seen["other"] = get_num_threads()
    with threads(1):
        t = threading.Thread(target=other)
        t.start()
        t.join()
        seen["inside"] = get_num_threads()
    assert seen == {"other": base, "inside": 1}
    assert get_num_threads() == base


def test_concurrent_callers_share_the_pool():
    outs = [np.zeros((300, 7)) for _ in range(4)]

    def run(o):
        with threads(2):
            _mark_rows(o)
    ts = [threading.Thread(target=run, args=(o,)) for o in outs]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for o in outs:
        np.testing.assert_array_equal(o, _expected(300, 7))


def test_small_launches_stay_on_the_calling_thread(monkeypatch):
    from ssaopost._kernels import _jit

    seen = set()

    def record(y0, y1, out):
        seen.add(threading.get_ident())
        out[y0:y1] += 1.0
    monkeypatch.setattr(_jit, "MIN_PARALLEL_ELEMENTS", 1000)
    out = np.zeros(200)
    with threads(2):
        launch_rows(record, 200, (out,), elements=out.size)
    assert seen == {threading.get_ident()} and (out == 1.0).all()


def test_bands_keep_their_minimum_height(monkeypatch):
    from ssaopost._kernels import _jit

    monkeypatch.setattr(_jit, "_max_threads", lambda: 2)       # two threads on any machine
    monkeypatch.setattr(_jit.numba.config, "DISABLE_JIT", False)  # (which runs serially)
    bands = []

    def record(y0, y1, out):
        bands.append((y0, y1))
        out[y0:y1] += 1.0
    out = np.zeros(45)
    with threads(2):
        launch_rows(record, 45, (out,), min_band_rows=4)
    assert (out == 1.0).all()
    assert min(y1 - y0 for y0, y1 in bands) >= 4 and len(bands) == 45 // 4


def test_rows_of_measures_work_on_the_named_array():
    rows = rows_of(0, 1, weight=2, work_index=1, min_band_rows=3)
    small, big = np.zeros((2, 10, 4)), np.zeros((100, 100))
    assert rows(small, big) == (10, 2 * big.size, 3)
    assert rows_of(0, 1)(small, big) == (10, small.size, 1)


def test_run_tasks_returns_results_in_order_each_task_on_one_thread():
    seen = []

    def task(i):
        def run():
            out = np.zeros((40, 5))
            _mark_rows(out)          # (a launch inside a task: its rows still all done)
            seen.append((threading.current_thread().name, get_num_threads()))
            return i, out
        return run
    with threads(2):
        callers = get_num_threads()
        results = run_tasks([task(i) for i in range(7)])
    assert [r[0] for r in results] == list(range(7))
    for _i, out in results:
        np.testing.assert_array_equal(out, _expected(40, 5))
    # several tasks on two threads: each on one; with the JIT off they run in turn on the caller
    expected = callers if numba.config.DISABLE_JIT else 1
    assert all(n == expected for _name, n in seen)


def test_run_tasks_on_one_thread_runs_them_in_the_caller_with_its_setting():
    names = []

    def task():
        names.append((threading.current_thread().name, get_num_threads()))
    with threads(1):
        run_tasks([task, task])
    assert names == [(threading.current_thread().name, 1)] * 2
    assert run_tasks([]) == []


def test_run_tasks_error_reaches_the_caller():
    def bad():
        raise RuntimeError("task failed")
    with threads(2):
        with pytest.raises(RuntimeError, match="task failed"):
            run_tasks([lambda: 1, bad, lambda: 3])


@inline_kernel
def _stage_sum(a, b):
    # an inlined stage taking arrays, as the GTAO pass's stages do
    t = 0.0
    for y in range(a.shape[0]):
        for x in range(a.shape[1]):
            t += a[y, x] * b[y, x, 1]
    return t


@kernel
def _through_views(a, b, out):
    va = borrowed(a)
    vb = borrowed(b)
    out[0] = _stage_sum(va, vb)
    out[1] = va.shape[0] * 100 + va.shape[1] * 10 + vb.shape[2]
    out[2] = va.strides[0] * 1000 + va.strides[1]
    va[0, 0] = 7.0              # the view writes the array itself
    vb[-1, -1, 1] = 9.0


def test_a_borrowed_view_reads_and_writes_the_array_itself():
    base = np.arange(60, dtype=np.float64).reshape(6, 10)
    a = base[::2, 1::3]                                  # strided, not contiguous
    b = np.arange(3 * 3 * 2, dtype=np.float32).reshape(3, 3, 2)
    want = float((a * b[..., 1]).sum())
    out = np.zeros(3)
    _through_views(a, b, out)
    assert out[0] == want
    assert out[1] == 3 * 100 + 3 * 10 + 2
    assert out[2] == a.strides[0] * 1000 + a.strides[1]
    assert base[0, 1] == 7.0 and b[2, 2, 1] == 9.0
