"""Any memory layout and float dtype gives the same answer as a contiguous float32 array."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

import gascn
from conftest import cloud

Layout = Callable[[NDArray[np.float32]], ArrayLike]


def strided(x: NDArray[np.float32]) -> NDArray[np.float32]:
    big = np.zeros((2 * len(x), 6), dtype=np.float32)
    big[::2, ::2] = x
    view = big[::2, ::2]
    assert not view.flags.c_contiguous and view.strides == (48, 8)
    return view


def reversed_rows(x: NDArray[np.float32]) -> NDArray[np.float32]:
    # Negative row stride: same points, listed backwards, reversed back again.
    rev = x[::-1].copy()[::-1]
    assert rev.strides[0] < 0
    return rev


def reversed_columns(x: NDArray[np.float32]) -> NDArray[np.float32]:
    v = np.ascontiguousarray(x[:, ::-1])[:, ::-1]
    assert v.strides[1] < 0
    return v


LAYOUTS: dict[str, Layout] = {
    "fortran": lambda x: np.asfortranarray(x),
    "strided": strided,
    "negative-rows": reversed_rows,
    "negative-columns": reversed_columns,
    "float64": lambda x: x.astype(np.float64),
    "float64-fortran": lambda x: np.asfortranarray(x.astype(np.float64)),
    "big-endian": lambda x: x.astype(">f4"),
    "big-endian-f8": lambda x: x.astype(">f8"),
    "list": lambda x: x.tolist(),
    "read-only": lambda x: _read_only(x),
}


def _read_only(x: NDArray[np.float32]) -> NDArray[np.float32]:
    y = x.copy()
    y.flags.writeable = False
    return y


@pytest.mark.parametrize("layout", LAYOUTS)
def test_layouts_agree(rng: np.random.Generator, layout: str) -> None:
    a, b = cloud(rng, 400), cloud(rng, 250)
    la, lb = LAYOUTS[layout](a), LAYOUTS[layout](b)

    for got, want in zip(gascn.knn(la, 6), gascn.knn(a, 6)):
        np.testing.assert_array_equal(got, want)
    for got, want in zip(gascn.nearest(la, lb), gascn.nearest(a, b)):
        np.testing.assert_array_equal(got, want)
    assert gascn.metrics(la, lb) == gascn.metrics(a, b)
    assert gascn.chamfer_distance(la, lb, kind="l2") == gascn.chamfer_distance(a, b, kind="l2")
    r, r0 = gascn.chamfer(la, lb), gascn.chamfer(a, b)
    np.testing.assert_array_equal(r.idx_gt_to_pred, r0.idx_gt_to_pred)


def test_float64_is_rounded_like_astype(rng: np.random.Generator) -> None:
    x = rng.random((300, 3)) * 1e3  # float64 values that are not float32-representable
    np.testing.assert_array_equal(gascn.knn(x, 5)[1], gascn.knn(x.astype(np.float32), 5)[1])
    # Point clouds keep float64 as float64 (the precision rule), in any layout or byte order.
    pc = gascn.PointCloud(x)
    assert pc.points.dtype == np.float64
    np.testing.assert_array_equal(pc.points, x)
    for layout in [np.asfortranarray(x)[::-2], x.astype(">f8"), x[:, ::-1]]:
        np.testing.assert_array_equal(gascn.PointCloud(layout).points, layout)


def test_inputs_are_not_modified(rng: np.random.Generator) -> None:
    a = np.asfortranarray(cloud(rng, 100))
    before = a.copy()
    gascn.knn(a, 3)
    gascn.metrics(a, a[::-1])
    np.testing.assert_array_equal(a, before)
    assert a.flags.f_contiguous
