"""The exception hierarchy and the mapping of every core error to it."""

from __future__ import annotations

import errno
import io
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike

import gascn

VALUE_ERRORS = [
    gascn.InvalidArgumentError,
    gascn.ShapeError,
    gascn.EmptyCloudError,
    gascn.NonFiniteError,
    gascn.FormatError,
    gascn.UnsupportedError,
]

def truncated_npy() -> bytes:
    """A valid NPY header for 10 × 3 float32 followed by only 7 values."""
    buf = io.BytesIO()
    np.save(buf, np.zeros((10, 3), dtype=np.float32))
    return buf.getvalue()[:-23 * 4]


PTS = np.random.default_rng(0).random((10, 3), dtype=np.float32)


def test_hierarchy() -> None:
    assert issubclass(gascn.GascnError, Exception)
    assert not issubclass(gascn.GascnError, ValueError)
    for cls in VALUE_ERRORS:
        assert issubclass(cls, gascn.GascnError) and issubclass(cls, ValueError), cls
        assert cls.__module__ == "gascn" and cls.__doc__
    assert issubclass(gascn.TorchError, gascn.GascnError)
    assert issubclass(gascn.TorchError, RuntimeError)
    assert not issubclass(gascn.TorchError, ValueError)
    assert gascn.ShapeError is gascn._gascn.ShapeError


def test_exceptions_pickle() -> None:
    with pytest.raises(gascn.ShapeError) as info:
        gascn.knn(np.zeros((3, 2)), 1)
    again = pickle.loads(pickle.dumps(info.value))
    assert type(again) is gascn.ShapeError and str(again) == str(info.value)


@pytest.mark.parametrize("k", [0, -1, 11])
def test_bad_k(k: int) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="`k`") as info:
        gascn.knn(PTS, k)
    assert isinstance(info.value, ValueError)


def test_k_without_self() -> None:
    gascn.knn(PTS, 9, include_self=False)
    with pytest.raises(gascn.InvalidArgumentError, match="itself excluded"):
        gascn.knn(PTS, 10, include_self=False)


@pytest.mark.parametrize(
    ("array", "seen"),
    [
        (np.zeros((5, 2)), r"float64 array of shape \(5, 2\)"),
        (np.zeros((5, 3), dtype=np.int64), r"int64 array of shape \(5, 3\)"),
        (np.zeros((5, 3), dtype=np.float16), r"float16 array of shape \(5, 3\)"),
        (np.zeros(9), r"float64 array of shape \(9,\)"),
        (np.zeros((2, 5, 3)), r"float64 array of shape \(2, 5, 3\)"),
        ([[1.0, 2.0]], r"float64 array of shape \(1, 2\)"),
        ("abc", r"numpy cannot convert"),
        ([[1.0, 2.0, 3.0], [1.0]], r"numpy cannot convert"),
    ],
)
def test_shape_errors_name_the_argument(array: ArrayLike, seen: str) -> None:
    with pytest.raises(gascn.ShapeError, match="argument `points`") as info:
        gascn.knn(array, 1)
    assert info.match(seen)
    assert info.match(r"\(N, 3\)")
    with pytest.raises(gascn.ShapeError, match="argument `gt`"):
        gascn.metrics(PTS, array)


def test_empty_cloud() -> None:
    with pytest.raises(gascn.EmptyCloudError, match="empty"):
        gascn.knn(np.zeros((0, 3), dtype=np.float32), 1)
    with pytest.raises(gascn.EmptyCloudError, match="ground truth"):
        gascn.chamfer_distance(PTS, np.zeros((0, 3)))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e300])
def test_non_finite(bad: float) -> None:
    x = PTS.astype(np.float64)
    x[4, 1] = bad  # 1e300 overflows float32 to inf
    with pytest.raises(gascn.NonFiniteError, match="point 4"):
        gascn.knn(x, 2)
    with pytest.raises(gascn.NonFiniteError):
        gascn.f_score(PTS, x)


@pytest.mark.parametrize("tau", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_tau(tau: float) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="`tau`"):
        gascn.metrics(PTS, PTS, tau=tau)


def test_bad_kind() -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="`kind`"):
        gascn.chamfer_distance(PTS, PTS, kind="l3")


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope" / "missing.ply"
    with pytest.raises(FileNotFoundError) as info:
        gascn.read_point_cloud(path)
    assert info.value.errno == errno.ENOENT
    assert info.value.filename == str(path)
    assert str(path) in str(info.value)


def test_directory(tmp_path: Path) -> None:
    d = tmp_path / "dir.ply"
    d.mkdir()
    with pytest.raises(IsADirectoryError) as info:
        gascn.read_point_cloud(d)
    assert info.value.filename == str(d)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_permission_denied(tmp_path: Path) -> None:
    p = tmp_path / "secret.xyz"
    p.write_text("0 0 0\n")
    p.chmod(0)
    with pytest.raises(PermissionError):
        gascn.read_point_cloud(p)


def test_write_into_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        gascn.write_point_cloud(tmp_path / "no" / "such" / "dir.ply", PTS)


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("bad.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n"),
        ("bad.pcd", b"VERSION 0.7\nFIELDS x y z\nthis is not a pcd header\n"),
        ("bad.npy", truncated_npy()),
        ("bad.xyz", b"0 0 0\n1 2 banana\n"),
    ],
)
def test_malformed_file(tmp_path: Path, name: str, content: bytes) -> None:
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(gascn.FormatError) as info:
        gascn.read_point_cloud(p)
    assert str(p) in str(info.value)
    assert isinstance(info.value, gascn.GascnError) and isinstance(info.value, ValueError)


def test_unsupported_extension(tmp_path: Path) -> None:
    p = tmp_path / "mesh.obj"
    p.write_text("v 0 0 0\n")
    with pytest.raises(gascn.UnsupportedError, match=r"\.obj"):
        gascn.read_point_cloud(p)
    with pytest.raises(gascn.UnsupportedError):
        gascn.write_point_cloud(tmp_path / "out.obj", PTS)


def test_unknown_format_name(tmp_path: Path) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="pcd-compressed"):
        gascn.write_point_cloud(tmp_path / "x.ply", PTS, format="obj")
    assert not (tmp_path / "x.ply").exists()


def test_mismatched_attribute_lengths(tmp_path: Path) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="normals"):
        gascn.write_point_cloud(tmp_path / "x.ply", PTS, normals=PTS[:5])
    with pytest.raises(gascn.ShapeError, match="argument `colors`"):
        gascn.PointCloud(PTS, colors=np.zeros((10, 3), dtype=np.float32))
    with pytest.raises(gascn.InvalidArgumentError, match="colours"):
        gascn.PointCloud(PTS, colors=np.zeros((3, 3), dtype=np.uint8))
