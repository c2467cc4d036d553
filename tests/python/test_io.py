"""Point-cloud files: round trips through every format, with normals and colours."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import gascn
from conftest import cloud

# format name → (extension, keeps normals, keeps colours)
FORMATS = {
    "ply": (".ply", True, True),
    "ply-ascii": (".ply", True, True),
    "ply-be": (".ply", True, True),
    "pcd": (".pcd", True, True),
    "pcd-ascii": (".pcd", True, True),
    "pcd-compressed": (".pcd", True, True),
    "npy": (".npy", False, False),
    "xyz": (".xyz", True, False),
}


@pytest.fixture
def attrs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pts = cloud(rng, 257) - 0.5
    nrm = rng.normal(size=(257, 3))
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    col = rng.integers(0, 256, size=(257, 3), dtype=np.uint8)
    return pts, nrm, col


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip(tmp_path: Path, attrs: tuple[np.ndarray, np.ndarray, np.ndarray], fmt: str) -> None:
    pts, nrm, col = attrs
    ext, has_normals, has_colors = FORMATS[fmt]
    path = tmp_path / f"cloud{ext}"
    gascn.write_point_cloud(path, pts, normals=nrm, colors=col, format=fmt)
    back = gascn.read_point_cloud(path)

    assert len(back) == len(pts)
    assert back.points.dtype == np.float32 and back.points.shape == (257, 3)
    # Text formats print the shortest round-tripping decimal, so every format is exact.
    np.testing.assert_array_equal(back.points, pts)
    if has_normals:
        assert back.normals is not None
        np.testing.assert_array_equal(back.normals, nrm)
    else:
        assert back.normals is None
    if has_colors:
        assert back.colors is not None and back.colors.dtype == np.uint8
        np.testing.assert_array_equal(back.colors, col)
    else:
        assert back.colors is None
    assert repr(back) == f"PointCloud(n=257, normals={has_normals}, colors={has_colors})"


@pytest.mark.parametrize("ext", [".ply", ".pcd", ".npy", ".xyz", ".txt", ".pts"])
def test_format_from_extension_and_str_paths(tmp_path: Path, rng: np.random.Generator, ext: str) -> None:
    pts = cloud(rng, 33)
    path = str(tmp_path / f"c{ext}")
    gascn.write_point_cloud(path, pts)
    back = gascn.read_point_cloud(path)
    np.testing.assert_array_equal(back.points, pts)
    assert back.normals is None and back.colors is None


def test_write_a_point_cloud_object(tmp_path: Path, attrs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    pts, nrm, col = attrs
    pc = gascn.PointCloud(pts, normals=nrm, colors=col)
    gascn.write_point_cloud(tmp_path / "a.pcd", pc)
    back = gascn.read_point_cloud(tmp_path / "a.pcd")
    np.testing.assert_array_equal(back.points, pts)
    assert back.normals is not None and back.colors is not None
    np.testing.assert_array_equal(back.colors, col)
    # Arguments replace the object's attributes.
    gascn.write_point_cloud(tmp_path / "b.ply", pc, colors=255 - col)
    again = gascn.read_point_cloud(tmp_path / "b.ply")
    assert again.colors is not None
    np.testing.assert_array_equal(again.colors, 255 - col)


def test_numpy_written_npy(tmp_path: Path, rng: np.random.Generator) -> None:
    x = rng.random((40, 3))
    np.save(tmp_path / "x.npy", x)
    back = gascn.read_point_cloud(tmp_path / "x.npy").points
    assert back.dtype == np.float64  # float64 stays float64
    np.testing.assert_array_equal(back, x)
    np.save(tmp_path / "f.npy", np.asfortranarray(x.astype(np.float32)))
    np.testing.assert_array_equal(gascn.read_point_cloud(tmp_path / "f.npy").points, x.astype(np.float32))


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("offset", [1e6, 1e7])
def test_float64_round_trips_far_from_the_origin(
    tmp_path: Path, rng: np.random.Generator, fmt: str, offset: float
) -> None:
    # UTM-like coordinates with millimetre detail: float32 steps by 0.0625 at 1e6, 1.0 at 1e7.
    pts = rng.random((50, 3)) * 10 + [offset, offset, -offset]
    path = tmp_path / f"far{FORMATS[fmt][0]}"
    gascn.write_point_cloud(path, pts, format=fmt)
    back = gascn.read_point_cloud(path)
    assert back.points.dtype == np.float64
    np.testing.assert_array_equal(back.points, pts)
    # The same through PointCloud and bytes.
    gascn.write_point_cloud(path, gascn.PointCloud(pts), format=fmt)
    again = gascn.read_point_cloud_bytes(path.read_bytes(), path.name).points
    np.testing.assert_array_equal(again, pts)
    # Asking for float32 gives float32.
    gascn.write_point_cloud(path, pts.astype(np.float32), format=fmt)
    assert gascn.read_point_cloud(path).points.dtype == np.float32


def test_written_npy_is_readable_by_numpy(tmp_path: Path, rng: np.random.Generator) -> None:
    pts = cloud(rng, 20)
    gascn.write_point_cloud(tmp_path / "x.npy", pts)
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), pts)


def test_point_cloud_is_frozen(rng: np.random.Generator) -> None:
    pc = gascn.PointCloud(cloud(rng, 5))
    assert len(pc) == 5 and pc.normals is None and pc.colors is None
    with pytest.raises(AttributeError):
        pc.points = np.zeros((1, 3))  # type: ignore[misc, assignment]
    with pytest.raises(ValueError, match="read-only"):
        pc.points[0, 0] = 1.0


@pytest.mark.parametrize("ext", ["ply", "pcd", "npy", "xyz"])
def test_read_point_cloud_bytes_is_read_point_cloud(tmp_path: Path, ext: str) -> None:
    pts = np.random.default_rng(3).random((50, 3)).astype(np.float32)
    path = tmp_path / f"c.{ext}"
    gascn.write_point_cloud(path, pts)
    data = path.read_bytes()
    want = gascn.read_point_cloud(path).points
    np.testing.assert_array_equal(gascn.read_point_cloud_bytes(data, path).points, want)
    np.testing.assert_array_equal(
        gascn.read_point_cloud_bytes(memoryview(data), "no-extension", format=ext).points, want
    )


def test_read_point_cloud_bytes_errors_name_the_source() -> None:
    with pytest.raises(gascn.FormatError, match="s3://bucket/scan.ply"):
        gascn.read_point_cloud_bytes(
            b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
            b"property float z\nend_header\n1 2 3\n4 5\n",
            "s3://bucket/scan.ply",
        )
    with pytest.raises(gascn.UnsupportedError, match="obj"):
        gascn.read_point_cloud_bytes(b"", "mesh.obj")
    with pytest.raises(gascn.InvalidArgumentError, match="format"):
        gascn.read_point_cloud_bytes(b"", "a.ply", format="nope")
