"""Meshes, surface sampling, the virtual depth camera and depth-image back-projection."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

import gascn

DATA = Path(__file__).resolve().parents[1] / "data"
CAN = DATA / "ycb_002_master_chef_can.ply"

# A unit square in the plane z = 0, as two triangles (counter-clockwise seen from +z).
SQUARE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


@pytest.fixture(scope="module")
def can() -> gascn.Mesh:
    return gascn.load_mesh(CAN)


@pytest.fixture(scope="module")
def can_surface(can: gascn.Mesh) -> NDArray[np.float32]:
    """A dense sample of the can's surface, the reference for "on the surface"."""
    return gascn.sample_surface(can, 300_000, seed=99).points


def corners(m: gascn.Mesh) -> NDArray[np.float32]:
    """(F, 3, 3) triangle corners: what a mesh is, whatever its vertex numbering."""
    return m.vertices[m.triangles]


# --- Mesh --------------------------------------------------------------------------------


def test_load_the_ycb_can(can: gascn.Mesh) -> None:
    assert can.vertices.shape == (8006, 3) and can.vertices.dtype == np.float32
    assert can.triangles.dtype == np.int64 and can.triangles.shape[1] == 3
    assert abs(len(can) - 16384) < 100 and len(can) == can.triangles.shape[0]
    assert repr(can) == f"Mesh(vertices=8006, triangles={len(can)})"
    assert 0 <= can.triangles.min() and can.triangles.max() < 8006
    assert not can.vertices.flags.writeable and not can.triangles.flags.writeable
    bounds = can.bounds
    assert bounds is not None
    lo, hi = bounds
    assert lo.shape == hi.shape == (3,) and lo.dtype == np.float32
    np.testing.assert_array_equal(lo, can.vertices.min(axis=0))
    np.testing.assert_array_equal(hi, can.vertices.max(axis=0))
    # A can about 10 cm across and 14 cm tall: the area is close to that of its cylinder.
    (r, height) = ((hi[0] - lo[0]) / 2, hi[2] - lo[2])
    assert can.area == pytest.approx(2 * np.pi * r * (r + height), rel=0.1)


def test_mesh_from_arrays() -> None:
    m = gascn.Mesh(SQUARE_V, SQUARE_F)
    assert len(m) == 2 and m.area == pytest.approx(1.0)
    np.testing.assert_array_equal(m.vertices, SQUARE_V)
    np.testing.assert_array_equal(m.triangles, SQUARE_F)
    # Lists, float64, Fortran order and any integer dtype give the same mesh.
    for v, f in [
        (SQUARE_V.tolist(), SQUARE_F.tolist()),
        (np.asfortranarray(SQUARE_V, dtype=np.float64), SQUARE_F.astype(np.uint32)),
        (SQUARE_V, SQUARE_F.astype(np.uint8)),
        (SQUARE_V, SQUARE_F.astype(">i2")),
        (SQUARE_V, np.asfortranarray(SQUARE_F.astype(np.uint64))),
    ]:
        other = gascn.Mesh(v, f)
        np.testing.assert_array_equal(other.vertices, m.vertices)
        np.testing.assert_array_equal(other.triangles, m.triangles)
    # The arrays are copies: changing the input afterwards changes nothing.
    f = SQUARE_F.copy()
    m2 = gascn.Mesh(SQUARE_V, f)
    f[0, 0] = 3
    assert m2.triangles[0, 0] == 0


def test_an_empty_mesh_has_no_bounds() -> None:
    m = gascn.Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    assert len(m) == 0 and m.bounds is None and m.area == 0.0


@pytest.mark.parametrize(
    ("triangles", "error"),
    [
        ([[0, 1, 4]], gascn.InvalidArgumentError),  # past the 4 vertices
        ([[0, -1, 2]], gascn.InvalidArgumentError),
        (np.array([[0, 1, 2**40]], dtype=np.uint64), gascn.InvalidArgumentError),
        (np.array([[0, 1, 2]], dtype=np.float64), gascn.ShapeError),
        ([[0, 1, 2.5]], gascn.ShapeError),
        (np.array([0, 1, 2]), gascn.ShapeError),
        (np.array([[0, 1, 2, 3]]), gascn.ShapeError),
        (np.array([[True, False, True]]), gascn.ShapeError),
    ],
)
def test_bad_triangles(triangles: ArrayLike, error: type[Exception]) -> None:
    with pytest.raises(error, match="triangles"):
        gascn.Mesh(SQUARE_V, triangles)


def test_bad_vertices() -> None:
    with pytest.raises(gascn.ShapeError, match="vertices"):
        gascn.Mesh(SQUARE_V[:, :2], SQUARE_F)
    with pytest.raises(gascn.ShapeError, match="vertices"):
        gascn.Mesh(SQUARE_V.astype(np.int32), SQUARE_F)
    bad = SQUARE_V.copy()
    bad[2, 1] = np.nan
    with pytest.raises(gascn.NonFiniteError):
        gascn.Mesh(bad, SQUARE_F)


def test_mesh_is_frozen(can: gascn.Mesh) -> None:
    with pytest.raises(AttributeError):
        can.vertices = np.zeros((3, 3), dtype=np.float32)  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        can.vertices[0, 0] = 1.0


@pytest.mark.parametrize("ext", ["ply", "obj", "off", "stl"])
def test_save_load_round_trip(tmp_path: Path, can: gascn.Mesh, ext: str) -> None:
    path = tmp_path / f"can.{ext}"
    gascn.save_mesh(path, can)
    back = gascn.load_mesh(str(path))  # str and PathLike both work
    assert len(back) == len(can)
    # OBJ renumbers vertices in order of use and STL merges corners: compare the corners.
    np.testing.assert_allclose(corners(back), corners(can), atol=1e-6)
    assert back.area == pytest.approx(can.area, rel=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left


def test_mesh_file_errors(tmp_path: Path, can: gascn.Mesh) -> None:
    with pytest.raises(FileNotFoundError) as e:
        gascn.load_mesh(tmp_path / "missing.obj")
    assert e.value.filename == str(tmp_path / "missing.obj")
    with pytest.raises(gascn.UnsupportedError):
        gascn.save_mesh(tmp_path / "can.xyz", can)
    with pytest.raises(FileNotFoundError):
        gascn.save_mesh(tmp_path / "no" / "such" / "dir.ply", can)
    (tmp_path / "bad.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(gascn.FormatError, match="bad.off"):
        gascn.load_mesh(tmp_path / "bad.off")
    with pytest.raises(FileNotFoundError):
        gascn.read_depth_png(tmp_path / "missing.png")


# --- sample_surface ----------------------------------------------------------------------


def test_sample_surface(can: gascn.Mesh) -> None:
    pc = gascn.sample_surface(can)
    assert isinstance(pc, gascn.PointCloud)
    assert pc.points.shape == (16384, 3) and pc.points.dtype == np.float32
    assert pc.normals is not None and pc.normals.shape == (16384, 3) and pc.colors is None
    np.testing.assert_allclose(np.linalg.norm(pc.normals, axis=1), 1.0, atol=1e-5)
    bounds = can.bounds
    assert bounds is not None
    lo, hi = bounds
    assert np.all(pc.points >= lo - 1e-6) and np.all(pc.points <= hi + 1e-6)
    # Deterministic for a seed, different across seeds.
    again = gascn.sample_surface(can, 16384, seed=0)
    np.testing.assert_array_equal(pc.points, again.points)
    np.testing.assert_array_equal(pc.normals, again.normals)
    other = gascn.sample_surface(can, seed=1)
    assert not np.array_equal(pc.points, other.points)
    assert len(gascn.sample_surface(can, n=5, seed=2**64 - 1)) == 5


def test_sample_surface_of_a_square() -> None:
    pc = gascn.sample_surface(gascn.Mesh(SQUARE_V, SQUARE_F), 1000, seed=3)
    assert np.all(pc.points[:, 2] == 0) and np.all((pc.points >= 0) & (pc.points <= 1))
    np.testing.assert_array_equal(pc.normals, np.tile([0.0, 0.0, 1.0], (1000, 1)))
    # Uniform by area: each half of the square gets about half the points.
    assert abs(np.mean(pc.points[:, 0] > pc.points[:, 1]) - 0.5) < 0.06


def test_sample_surface_errors(can: gascn.Mesh) -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="n"):
        gascn.sample_surface(can, 0)
    with pytest.raises(gascn.InvalidArgumentError, match="n"):
        gascn.sample_surface(can, -5)
    with pytest.raises(gascn.InvalidArgumentError, match="seed"):
        gascn.sample_surface(can, 10, seed=-1)
    with pytest.raises(gascn.InvalidArgumentError, match="seed"):
        gascn.sample_surface(can, 10, seed=2**64)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.sample_surface(gascn.Mesh(SQUARE_V, np.zeros((0, 3), dtype=int)))
    with pytest.raises(TypeError):
        gascn.sample_surface(SQUARE_V)  # type: ignore[arg-type]


# --- scan --------------------------------------------------------------------------------


def max_distance(points: NDArray[np.float32], surface: NDArray[np.float32]) -> float:
    d, _ = gascn.nearest(points, surface)
    return float(d.max())


def check_pose(view: gascn.View) -> None:
    t = view.camera_to_object
    assert t.shape == (4, 4) and t.dtype == np.float64 and not t.flags.writeable
    np.testing.assert_array_equal(t[3], [0, 0, 0, 1])
    r = t[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def to_camera(view: gascn.View) -> NDArray[np.float64]:
    t = view.camera_to_object
    p = view.points.astype(np.float64)
    return (p - t[:3, 3]) @ t[:3, :3]  # R^T (p - eye), row by row


@pytest.mark.parametrize("noise", ["off", "light", "realistic"])
def test_scan_points_lie_on_the_surface(
    can: gascn.Mesh, can_surface: NDArray[np.float32], noise: str
) -> None:
    views = gascn.scan(can, views=4, noise=noise, seed=5)
    assert len(views) == 4
    for v in views:
        assert isinstance(v, gascn.View) and repr(v) == f"View(n={len(v)})"
        assert v.points.dtype == np.float32 and v.points.shape == (len(v), 3)
        assert len(v) > 500 and not v.points.flags.writeable
        check_pose(v)
        # 300k samples are ~0.5 mm apart; noise adds about a millimetre at 20-30 cm.
        assert max_distance(v.points, can_surface) < (1.5e-3 if noise == "off" else 4e-3), noise


def test_scan_is_in_the_meshs_frame(can: gascn.Mesh, can_surface: NDArray[np.float32]) -> None:
    """The cameras orbit the bounding-box centre, and results come back in the mesh's frame,
    wherever the mesh is."""
    shift = np.array([3.0, -2.0, 10.0], dtype=np.float32)
    moved = gascn.Mesh(can.vertices + shift, can.triangles)
    bounds = moved.bounds
    assert bounds is not None
    centre = (bounds[0].astype(np.float64) + bounds[1]) / 2
    views = gascn.scan(moved, views=3, noise="off", seed=1, distance=0.4)
    for v in views:
        assert len(v) > 100
        eye = v.camera_to_object[:3, 3]
        assert np.linalg.norm(eye - centre) == pytest.approx(0.4, rel=1e-5)
        # The optical axis (camera z, the rotation's third column) points at the centre.
        axis = v.camera_to_object[:3, 2]
        np.testing.assert_allclose(axis, (centre - eye) / 0.4, atol=1e-5)
        assert max_distance(v.points - shift, can_surface) < 1.5e-3


def test_scan_points_project_into_the_image(can: gascn.Mesh) -> None:
    """Mapped back through the pose, every point is in front of the camera and inside the
    W x H image of the pinhole (f scaled with the width, principal point at the centre)."""
    w, h = 200, 100
    f = 100.0 * w / 160
    for v in gascn.scan(can, views=3, noise="off", seed=2, width=w, height=h):
        p = to_camera(v)
        assert np.all(p[:, 2] > 0)
        u = f * p[:, 0] / p[:, 2] + w / 2
        row = f * p[:, 1] / p[:, 2] + h / 2
        assert np.all((u > -0.5 - 1e-3) & (u < w - 0.5 + 1e-3))
        assert np.all((row > -0.5 - 1e-3) & (row < h - 0.5 + 1e-3))
        # Pixel centres: u and v are integers up to float32 rounding of the points.
        assert np.abs(u - np.round(u)).max() < 1e-2


def test_scan_is_deterministic(can: gascn.Mesh) -> None:
    a = gascn.scan(can, views=3, seed=11)
    b = gascn.scan(can, views=3, seed=11)
    for va, vb in zip(a, b, strict=True):
        np.testing.assert_array_equal(va.points, vb.points)
        np.testing.assert_array_equal(va.camera_to_object, vb.camera_to_object)
    c = gascn.scan(can, views=3, seed=12)
    assert not np.array_equal(a[0].camera_to_object, c[0].camera_to_object)


def test_scan_noise_changes_the_points_not_the_poses(can: gascn.Mesh) -> None:
    off = gascn.scan(can, views=2, noise="off", seed=4)
    real = gascn.scan(can, views=2, noise="Realistic", seed=4)
    for o, r in zip(off, real, strict=True):
        np.testing.assert_array_equal(o.camera_to_object, r.camera_to_object)
        assert len(r) <= len(o)  # losses only remove returns
        assert not np.array_equal(o.points[: len(r)], r.points)


def test_scan_resolution_and_focal(can: gascn.Mesh) -> None:
    (small,) = gascn.scan(can, views=1, noise="off", seed=3)
    (large,) = gascn.scan(can, views=1, noise="off", seed=3, width=320, height=240)
    # Twice the resolution with the focal length scaled along: about 4 x the returns.
    assert 3.5 < len(large) / len(small) < 4.5
    (narrow,) = gascn.scan(can, views=1, noise="off", seed=3, focal=200.0, distance=0.3)
    (wide,) = gascn.scan(can, views=1, noise="off", seed=3, focal=100.0, distance=0.3)
    assert len(narrow) > 2 * len(wide)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"noise": "heavy"},
        {"views": 0},
        {"views": -1},
        {"width": 0},
        {"height": -3},
        {"width": 2**40},
        {"focal": 0.0},
        {"focal": float("nan")},
        {"distance": -1.0},
        {"distance": float("inf")},
        {"seed": -1},
    ],
)
def test_scan_argument_errors(can: gascn.Mesh, kwargs: dict[str, object]) -> None:
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.scan(can, **kwargs)  # type: ignore[arg-type]


def test_scan_units(can: gascn.Mesh, can_surface: NDArray[np.float32]) -> None:
    """The sensor model is in metres: a millimetre mesh needs units="mm", and its views come
    back in millimetres with the noise of the metre mesh."""
    can_mm = gascn.Mesh(can.vertices * 1000, can.triangles)
    with pytest.raises(gascn.InvalidArgumentError, match=r"units.*implausible for metres"):
        gascn.scan(can_mm, views=1)
    metres = gascn.scan(can, views=2, seed=4)
    for units in ["mm", 0.001]:
        mm = gascn.scan(can_mm, views=2, seed=4, units=units)
        for a, b in zip(metres, mm):
            assert abs(len(a) - len(b)) <= 0.02 * len(a)
            np.testing.assert_allclose(b.camera_to_object[:3, 3], a.camera_to_object[:3, 3] * 1000, rtol=1e-6)
            # Distance to the surface: the same sensor error, in mm for the mm mesh (noise on
            # the mm numbers taken as metres would be ~100x larger).
            d_m = gascn.nearest(a.points, can_surface)[0].mean()
            d_mm = gascn.nearest(b.points / 1000, can_surface)[0].mean()
            assert 0.7 < d_mm / d_m < 1.4, (d_m, d_mm)
    # No check with the sensor off, and a stated unit is taken as given.
    assert len(gascn.scan(can_mm, views=1, noise="off")[0]) > 500
    assert len(gascn.scan(can_mm, views=1, units="m")[0]) > 500
    for bad in ["furlong", -1.0, 0, [1.0]]:
        with pytest.raises(gascn.InvalidArgumentError, match="units"):
            gascn.scan(can, views=1, units=bad)  # type: ignore[arg-type]


def test_scan_of_a_mesh_without_triangles() -> None:
    with pytest.raises(gascn.InvalidArgumentError, match="triangles"):
        gascn.scan(gascn.Mesh(SQUARE_V, np.zeros((0, 3), dtype=np.int32)))


# --- depth_to_points ---------------------------------------------------------------------

K = (50.0, 40.0, 3.5, 2.0)  # fx, fy, cx, cy


def plane(z: float, h: int = 5, w: int = 8) -> NDArray[np.float64]:
    """The analytic back-projection of a constant-depth (H, W) image, row-major."""
    fx, fy, cx, cy = K
    v, u = np.mgrid[0:h, 0:w]
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, np.full(u.shape, z)], -1).reshape(-1, 3)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_depth_to_points_of_a_plane(dtype: type[np.floating]) -> None:
    depth: NDArray[np.floating] = np.full((5, 8), 1.25, dtype=dtype)
    pts = gascn.depth_to_points(depth, K)
    assert pts.dtype == np.float32 and pts.shape == (40, 3)
    np.testing.assert_allclose(pts, plane(1.25), rtol=1e-6, atol=1e-7)
    # depth_scale is ignored for float images.
    np.testing.assert_array_equal(gascn.depth_to_points(depth, K, depth_scale=-7.0), pts)


def test_uint16_and_float_depth_agree() -> None:
    raw = np.full((5, 8), 1250, dtype=np.uint16)
    np.testing.assert_array_equal(
        gascn.depth_to_points(raw, list(K)), gascn.depth_to_points(raw / 1000.0, K)
    )
    np.testing.assert_allclose(
        gascn.depth_to_points(raw, np.array(K), depth_scale=10000.0), plane(0.125), rtol=1e-6
    )
    # Byte order and layout do not matter.
    np.testing.assert_array_equal(
        gascn.depth_to_points(raw.astype(">u2"), K), gascn.depth_to_points(raw, K)
    )
    ramp = np.arange(40, dtype=np.uint16).reshape(5, 8) + 100
    np.testing.assert_array_equal(
        gascn.depth_to_points(np.asfortranarray(ramp), K),
        gascn.depth_to_points(ramp.astype(np.float64) / 1000, K),
    )
    np.testing.assert_array_equal(
        gascn.depth_to_points(ramp.T[::-1], K[:2] + (2.0, 3.5)),
        gascn.depth_to_points(np.ascontiguousarray(ramp.T[::-1]), K[:2] + (2.0, 3.5)),
    )


def test_invalid_pixels_are_skipped() -> None:
    depth = np.full((5, 8), 2.0)
    depth[0, 0], depth[1, 2], depth[2, 3], depth[4, 7] = 0.0, np.nan, -1.0, np.inf
    pts = gascn.depth_to_points(depth, K)
    keep = np.ones(40, dtype=bool)
    keep[[0, 10, 19, 39]] = False
    np.testing.assert_allclose(pts, plane(2.0)[keep], rtol=1e-6)
    raw = np.full((5, 8), 2000, dtype=np.uint16)
    raw[0, 0] = 0
    assert len(gascn.depth_to_points(raw, K)) == 39
    assert gascn.depth_to_points(np.zeros((5, 8), dtype=np.uint16), K).shape == (0, 3)


def test_depth_mask() -> None:
    depth = np.full((5, 8), 2.0, dtype=np.float32)
    mask = np.zeros((5, 8), dtype=bool)
    mask[1:3, 2:6] = True
    pts = gascn.depth_to_points(depth, K, mask=mask)
    np.testing.assert_allclose(pts, plane(2.0)[mask.ravel()], rtol=1e-6)
    # Integers: nonzero keeps the pixel.
    masks: list[ArrayLike] = [mask.astype(np.uint8) * 255, mask.astype(np.int64) * -3, mask.tolist()]
    for m in masks:
        np.testing.assert_array_equal(gascn.depth_to_points(depth, K, mask=m), pts)


@pytest.mark.parametrize(
    ("depth", "mask"),
    [
        (np.ones((5, 8), dtype=np.int32), None),
        (np.ones((5, 8), dtype=np.float16), None),
        (np.ones((5, 8, 1)), None),
        (np.ones(40), None),
        (np.ones((5, 8)), np.ones((8, 5), dtype=bool)),
        (np.ones((5, 8)), np.ones((5, 8, 1), dtype=bool)),
        (np.ones((5, 8)), np.ones((5, 8), dtype=np.float32)),
    ],
)
def test_depth_shape_errors(depth: NDArray[np.generic], mask: NDArray[np.generic] | None) -> None:
    with pytest.raises(gascn.ShapeError, match="mask" if mask is not None else "depth"):
        gascn.depth_to_points(depth, K, mask=mask)


def test_depth_argument_errors() -> None:
    depth = np.ones((5, 8), dtype=np.uint16)
    with pytest.raises(gascn.InvalidArgumentError, match="intrinsics"):
        gascn.depth_to_points(depth, K[:3])
    with pytest.raises(gascn.InvalidArgumentError, match="fx"):
        gascn.depth_to_points(depth, (0.0,) + K[1:])
    with pytest.raises(gascn.InvalidArgumentError, match="depth_scale"):
        gascn.depth_to_points(depth, K, depth_scale=0.0)
    with pytest.raises(gascn.InvalidArgumentError):
        gascn.depth_to_points(np.ones((0, 8), dtype=np.uint16), K)
    with pytest.raises(TypeError):
        gascn.depth_to_points(depth, "1234")  # type: ignore[arg-type]


def png16(raw: NDArray[np.uint16]) -> bytes:
    """A 16-bit grayscale PNG of `raw` (no Pillow needed)."""
    h, w = raw.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = b"".join(b"\0" + row.astype(">u2").tobytes() for row in raw)
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def test_read_depth_png(tmp_path: Path) -> None:
    raw = (np.arange(6 * 9, dtype=np.uint16).reshape(6, 9) * 1000).astype(np.uint16)
    path = tmp_path / "depth.png"
    path.write_bytes(png16(raw))
    back = gascn.read_depth_png(path)
    assert back.dtype == np.uint16 and back.shape == (6, 9)
    np.testing.assert_array_equal(back, raw)
    pts = gascn.depth_to_points(back, (10.0, 10.0, 4.0, 3.0), depth_scale=1000.0)
    assert len(pts) == raw.size - 1  # pixel (0, 0) is 0
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(gascn.FormatError):
        gascn.read_depth_png(tmp_path / "bad.png")


def test_procedural_shapes_are_deterministic_closed_meshes() -> None:
    names = gascn.shape_categories()
    assert len(names) >= 8
    assert {"bottle", "mug", "chair", "table"} <= set(names)
    a = gascn.procedural_shape("mug", seed=3)
    b = gascn.procedural_shape("MUG", seed=3)
    c = gascn.procedural_shape("mug", seed=4)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    assert a.vertices.shape != c.vertices.shape or not np.array_equal(a.vertices, c.vertices)
    bounds = a.bounds
    assert bounds is not None
    lo, hi = bounds
    assert abs(float(lo[2])) < 1e-4  # resting on z = 0
    assert 0.05 < float(hi[2]) < 0.3  # a mug, in metres
    assert a.area > 0
    with pytest.raises(gascn.InvalidArgumentError, match="bottle"):
        gascn.procedural_shape("spaceship")
    # It scans like any mesh.
    views = gascn.scan(a, views=2, seed=1)
    assert all(len(v) > 0 for v in views)


def test_scan_elevation_band_keeps_cameras_above_the_horizon() -> None:
    mesh = gascn.procedural_shape("bottle", seed=1)
    bounds = mesh.bounds
    assert bounds is not None
    centre = (bounds[0] + bounds[1]) / 2
    views = gascn.scan(mesh, views=6, seed=2, elevation=(30.0, 60.0))
    for v in views:
        eye = v.camera_to_object[:3, 3] - centre
        elevation = np.degrees(np.arcsin(eye[2] / np.linalg.norm(eye)))
        assert 30.0 - 1e-6 <= elevation <= 60.0 + 1e-6
    y_up = gascn.scan(mesh, views=2, seed=2, elevation=(30.0, 60.0), up=(0.0, 1.0, 0.0))
    eye = y_up[0].camera_to_object[:3, 3] - centre
    assert np.degrees(np.arcsin(eye[1] / np.linalg.norm(eye))) >= 30.0 - 1e-6
    with pytest.raises(gascn.InvalidArgumentError, match="elevation"):
        gascn.scan(mesh, elevation=(60.0, 10.0))
    with pytest.raises(gascn.InvalidArgumentError, match="up"):
        gascn.scan(mesh, elevation=(0.0, 10.0), up=(0.0, 1.0))
