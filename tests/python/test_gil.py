"""Long work runs with the GIL released: Python keeps running beside it."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import gascn

CAN = Path(__file__).resolve().parents[1] / "data" / "ycb_002_master_chef_can.ply"


def assert_runs_beside_python(call: Callable[[], object]) -> None:
    """Runs `call` in a thread and counts in this one meanwhile."""
    # How fast this thread counts on its own, to scale the threshold to the machine.
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < 0.05:
        n += 1
    rate = n / (time.perf_counter() - t0)

    started, done = threading.Event(), threading.Event()
    elapsed: list[float] = []

    def work() -> None:
        started.set()
        t = time.perf_counter()
        call()
        elapsed.append(time.perf_counter() - t)
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    started.wait()
    counter = 0
    while not done.is_set():
        counter += 1
    worker.join()

    # While a call holds the GIL this loop cannot run; released, it runs throughout (on a
    # shared core, at some fraction of its solo rate). Measured on 2 cores: ≈ 1.9 × the solo
    # rate for knn (the bare loop is faster than the timed one), ≈ 0.04 × for a GIL-holding
    # call of the same length (`sorted` of a 3M-float list).
    (duration,) = elapsed
    assert duration > 0.05, "the workload is too small to tell"
    assert counter > 0.25 * rate * duration, (counter, rate, duration)


def test_knn_releases_the_gil() -> None:
    pts = np.random.default_rng(1).random((200_000, 3), dtype=np.float32)
    gascn.knn(pts[:1000], 16)  # warm up the thread pool
    assert_runs_beside_python(lambda: gascn.knn(pts, 16))


@pytest.fixture(scope="module")
def can() -> gascn.Mesh:
    return gascn.load_mesh(CAN)


def test_scan_releases_the_gil(can: gascn.Mesh) -> None:
    gascn.scan(can, views=2)  # warm up the thread pool
    # ≈ 0.3 s on 2 cores.
    assert_runs_beside_python(lambda: gascn.scan(can, views=12, width=480, height=360))


def test_sample_surface_releases_the_gil(can: gascn.Mesh) -> None:
    # ≈ 0.15 s on 2 cores.
    assert_runs_beside_python(lambda: gascn.sample_surface(can, 2_000_000))


def test_completer_releases_the_gil() -> None:
    completer = gascn.Completer(device="cpu")
    (view,) = gascn.scan(gascn.procedural_shape("bottle", seed=2), views=1, noise="off")
    completer.complete(view.points)  # warm up libtorch
    # ≈ 20 ms per cloud on 2 cores: 24 clouds take ≈ 0.5 s.
    assert_runs_beside_python(lambda: completer.complete_batch([view.points] * 24))
    assert_runs_beside_python(lambda: [completer.complete(view.points) for _ in range(10)])
