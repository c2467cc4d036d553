"""`knn`, `knn_batch` and `nearest` against scipy's cKDTree (float64 on the same float32 points)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import gascn
from conftest import KINDS, SIZES, cloud


def sq_dist_of(pts: NDArray[np.float32], idx: NDArray[np.int64]) -> NDArray[np.float64]:
    """Squared distances from each point to the neighbours `idx` names, in float64."""
    p = pts.astype(np.float64)
    return np.asarray(np.sum((p[:, None, :] - p[idx]) ** 2, axis=-1), dtype=np.float64)


def assert_sq_close(got: NDArray[np.floating], want: NDArray[np.floating]) -> None:
    # float32 evaluation of dx²+dy²+dz² against float64: a few float32 ulps.
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-30)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("include_self", [True, False])
def test_knn_matches_ckdtree(rng: np.random.Generator, n: int, kind: str, include_self: bool) -> None:
    pts = cloud(rng, n, kind)
    avail = n if include_self else n - 1
    if avail < 1:
        with pytest.raises(gascn.InvalidArgumentError):
            gascn.knn(pts, 1, include_self=include_self)
        return
    k = min(8, avail)
    idx, d2 = gascn.knn(pts, k, include_self=include_self)

    assert idx.shape == (n, k) and idx.dtype == np.int64
    assert d2.shape == (n, k) and d2.dtype == np.float32
    assert idx.flags.c_contiguous and d2.flags.c_contiguous
    assert np.all((idx >= 0) & (idx < n))
    # Nearest first; each row names distinct points.
    assert np.all(np.diff(d2, axis=1) >= 0)
    assert all(len(set(row)) == k for row in idx.tolist())
    if include_self:
        np.testing.assert_array_equal(idx[:, 0], np.arange(n))
        np.testing.assert_array_equal(d2[:, 0], 0.0)
    else:
        assert not np.any(idx == np.arange(n)[:, None])

    # The returned distances are those of the returned indices ...
    assert_sq_close(d2, sq_dist_of(pts, idx))
    # ... and they are the k smallest: compare the sorted distance lists (tie-independent).
    tree = cKDTree(pts.astype(np.float64))
    ref_d, ref_i = tree.query(pts.astype(np.float64), k=k + 1)
    ref_d = ref_d.reshape(n, k + 1)
    ref_i = ref_i.reshape(n, k + 1)
    # The k+1 nearest include the point itself at distance 0 (or a duplicate of it).
    want = ref_d[:, :k] if include_self else ref_d[:, 1 : k + 1]
    assert_sq_close(d2, want**2)

    # Indices against a brute-force oracle that sorts by float64 distance, ties by index (the
    # core's documented rule), on every row whose order is unambiguous: consecutive distances
    # among the k+1 nearest are either exactly equal (duplicates: same tie in float32) or
    # clearly apart (not a float32-vs-float64 rounding near-tie).
    order, sorted_d = brute_force_order(pts, include_self)
    s = sorted_d[:, : k + 1] if sorted_d.shape[1] > k else sorted_d
    gaps = np.diff(s, axis=1)
    clear = np.all((gaps == 0) | (gaps > 1e-5 * s[:, 1:]), axis=1)
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(idx[clear], order[clear, :k])


def brute_force_order(pts: NDArray[np.float32], include_self: bool) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """All points sorted by float64 squared distance from each point (stable: ties by index);
    the point itself first (include_self) or last (excluded)."""
    p = pts.astype(np.float64)
    n = len(p)
    order = np.empty((n, n), dtype=np.int64)
    sorted_d = np.empty((n, n), dtype=np.float64)
    for lo in range(0, n, 256):
        rows = np.arange(lo, min(lo + 256, n))
        d = np.sum((p[rows, None, :] - p[None, :, :]) ** 2, axis=-1)
        d[np.arange(len(rows)), rows] = -1.0 if include_self else np.inf
        o = np.argsort(d, axis=1, kind="stable")
        order[rows] = o
        sorted_d[rows] = np.take_along_axis(d, o, axis=1)
    if include_self:
        sorted_d[:, 0] = 0.0
    else:
        order, sorted_d = order[:, :-1], sorted_d[:, :-1]
    return order, sorted_d


def test_knn_example_from_docs() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]], dtype=np.float32)
    idx, d2 = gascn.knn(pts, 2)
    np.testing.assert_array_equal(idx, [[0, 1], [1, 0], [2, 1]])
    np.testing.assert_array_equal(d2, [[0, 1], [0, 1], [0, 4]])
    idx, d2 = gascn.knn(pts, 2, include_self=False)
    np.testing.assert_array_equal(idx, [[1, 2], [0, 2], [1, 0]])
    np.testing.assert_array_equal(d2, [[1, 9], [1, 4], [4, 9]])


def test_knn_ties_break_by_index() -> None:
    # Point 0 has four neighbours at distance 1; the smaller indices win.
    pts = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=np.float32)
    idx, _ = gascn.knn(pts, 3, include_self=False)
    np.testing.assert_array_equal(idx[0], [1, 2, 3])


def test_knn_batch_equals_knn_per_cloud(rng: np.random.Generator) -> None:
    clouds = [cloud(rng, n) for n in (5, 300, 64)]
    out = gascn.knn_batch(clouds, 4)
    assert isinstance(out, list) and len(out) == 3
    for c, (idx, d2) in zip(clouds, out):
        i1, d1 = gascn.knn(c, 4)
        np.testing.assert_array_equal(idx, i1)
        np.testing.assert_array_equal(d2, d1)


def test_knn_batch_error_names_cloud(rng: np.random.Generator) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="cloud 1"):
        gascn.knn_batch([cloud(rng, 10), cloud(rng, 3)], 5)
    with pytest.raises(gascn.ShapeError, match=r"clouds\[1\]"):
        gascn.knn_batch([cloud(rng, 10), np.zeros((4, 2))], 2)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", SIZES)
def test_nearest_matches_ckdtree(rng: np.random.Generator, n: int, kind: str) -> None:
    a = cloud(rng, n, kind)
    b = cloud(rng, max(n // 2, 1) + 3, kind)
    d, i = gascn.nearest(a, b)
    assert d.shape == (n,) and d.dtype == np.float64
    assert i.shape == (n,) and i.dtype == np.int64
    ref_d, _ = cKDTree(b.astype(np.float64)).query(a.astype(np.float64))
    np.testing.assert_allclose(d, ref_d, rtol=1e-6, atol=1e-30)
    # The reported distance is the exact float64 distance to the reported point.
    np.testing.assert_allclose(
        d, np.linalg.norm(a.astype(np.float64) - b.astype(np.float64)[i], axis=1), rtol=1e-12, atol=0
    )
