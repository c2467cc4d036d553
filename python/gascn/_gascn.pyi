# Type stubs of the `gascn._gascn` extension module (crates/gascn-py). Checked against the
# built module by `python -m mypy.stubtest gascn._gascn` (tests/python/test_stubs.py).
# Docstrings live in the Rust `///` comments; these stubs carry types only.

import os
from collections.abc import Sequence
from typing import Any, Literal, TypeAlias, TypedDict, final, overload, type_check_only

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Positions at the precision of their source: float32, or float64 for float64 input/files.
_Positions: TypeAlias = NDArray[np.float32] | NDArray[np.float64]

__all__ = [
    "__version__",
    "GascnError",
    "InvalidArgumentError",
    "ShapeError",
    "EmptyCloudError",
    "NonFiniteError",
    "FormatError",
    "UnsupportedError",
    "TorchError",
    "ChamferResult",
    "PointCloud",
    "chamfer_distance",
    "f_score",
    "metrics",
    "metrics_batch",
    "chamfer",
    "knn",
    "knn_batch",
    "nearest",
    "read_point_cloud",
    "read_point_cloud_bytes",
    "write_point_cloud",
    "set_num_threads",
    "get_num_threads",
    "densify",
    "Mesh",
    "View",
    "load_mesh",
    "procedural_shape",
    "save_mesh",
    "sample_surface",
    "scan",
    "shape_categories",
    "depth_to_points",
    "read_depth_png",
    "Completer",
    "Completion",
    "evaluate",
    "Registration",
    "icp",
]

__version__: str

# A batch of clouds: a sequence of (N_i, 3) arrays, or one stacked (B, N, 3) array.
_Clouds: TypeAlias = Sequence[ArrayLike] | NDArray[np.floating]

@type_check_only
class Metrics(TypedDict):
    """The dict returned by `metrics`, `metrics_batch` and `evaluate` (a typing-only name)."""

    cd_l1: float
    cd_l2: float
    f_score: float
    precision: float
    recall: float
    tau: float
    n_pred: int
    n_gt: int

class GascnError(Exception): ...
class InvalidArgumentError(GascnError, ValueError): ...
class ShapeError(GascnError, ValueError): ...
class EmptyCloudError(GascnError, ValueError): ...
class NonFiniteError(GascnError, ValueError): ...
class FormatError(GascnError, ValueError): ...
class UnsupportedError(GascnError, ValueError): ...
class TorchError(GascnError, RuntimeError): ...

@final
class ChamferResult:
    @property
    def cd_l1(self) -> float: ...
    @property
    def cd_l2(self) -> float: ...
    @property
    def f_score(self) -> float: ...
    @property
    def precision(self) -> float: ...
    @property
    def recall(self) -> float: ...
    @property
    def tau(self) -> float: ...
    @property
    def n_pred(self) -> int: ...
    @property
    def n_gt(self) -> int: ...
    @property
    def dist_pred_to_gt(self) -> NDArray[np.float64]: ...
    @property
    def idx_pred_to_gt(self) -> NDArray[np.int64]: ...
    @property
    def dist_gt_to_pred(self) -> NDArray[np.float64]: ...
    @property
    def idx_gt_to_pred(self) -> NDArray[np.int64]: ...

@final
class PointCloud:
    def __new__(
        cls,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        colors: ArrayLike | None = None,
    ) -> PointCloud: ...
    @property
    def points(self) -> _Positions: ...
    @property
    def normals(self) -> NDArray[np.float32] | None: ...
    @property
    def colors(self) -> NDArray[np.uint8] | None: ...
    def __len__(self) -> int: ...

@final
class Mesh:
    def __new__(cls, vertices: ArrayLike, triangles: ArrayLike) -> Mesh: ...
    @property
    def vertices(self) -> NDArray[np.float32]: ...
    @property
    def triangles(self) -> NDArray[np.int64]: ...
    @property
    def area(self) -> float: ...
    @property
    def bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]] | None: ...
    def __len__(self) -> int: ...

@final
class View:
    @property
    def points(self) -> NDArray[np.float32]: ...
    @property
    def camera_to_object(self) -> NDArray[np.float64]: ...
    def __len__(self) -> int: ...

@final
class Completion:
    @property
    def coarse(self) -> _Positions: ...
    @property
    def fine(self) -> _Positions: ...
    @property
    def normals(self) -> NDArray[np.float32] | None: ...
    @property
    def coarse_normals(self) -> NDArray[np.float32] | None: ...
    @property
    def sigma(self) -> NDArray[np.float32] | None: ...
    @property
    def input_points(self) -> int: ...

@final
class Completer:
    def __new__(
        cls,
        model: str | os.PathLike[str] | None = None,
        device: str = "auto",
        input_points: int | None = 2048,
        up: Sequence[float] | None = None,
        precision: str = "fp32",
        batch_size: int = 8,
        seed: int = 0,
        keep_input: bool = True,
    ) -> Completer: ...
    @property
    def name(self) -> str: ...
    @property
    def device(self) -> str: ...
    @property
    def min_points(self) -> int: ...
    @property
    def coarse_points(self) -> int: ...
    @property
    def fine_points(self) -> int: ...
    @property
    def input_points(self) -> int | None: ...
    @property
    def up(self) -> tuple[float, float, float] | None: ...
    @property
    def precision(self) -> str: ...
    @property
    def batch_size(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def config(self) -> dict[str, Any]: ...
    def complete(self, points: ArrayLike, camera: Sequence[float] | None = None) -> Completion: ...
    @overload
    def complete_batch(
        self, clouds: _Clouds, errors: Literal["raise"] = "raise"
    ) -> list[Completion]: ...
    @overload
    def complete_batch(
        self, clouds: _Clouds, errors: Literal["return"]
    ) -> list[Completion | GascnError]: ...
    @overload
    def complete_batch(
        self, clouds: _Clouds, errors: str = "raise"
    ) -> list[Completion] | list[Completion | GascnError]: ...

def chamfer_distance(a: ArrayLike, b: ArrayLike, kind: str = "l1") -> float: ...
def f_score(a: ArrayLike, b: ArrayLike, tau: float = 0.01) -> float: ...
def metrics(pred: ArrayLike, gt: ArrayLike, tau: float = 0.01) -> Metrics: ...
def metrics_batch(
    preds: _Clouds, gts: _Clouds, tau: float = 0.01
) -> list[Metrics]: ...
def evaluate(pred: ArrayLike, gt: ArrayLike, tau: float = 0.01) -> Metrics: ...
def chamfer(pred: ArrayLike, gt: ArrayLike, tau: float = 0.01) -> ChamferResult: ...
@final
class Registration:
    @property
    def transform(self) -> NDArray[np.float64]: ...
    @property
    def rmse(self) -> float: ...
    @property
    def inlier_fraction(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def converged(self) -> bool: ...

def icp(
    src: ArrayLike,
    dst: ArrayLike,
    method: str = "point-to-point",
    dst_normals: ArrayLike | None = None,
    max_iterations: int = 50,
    tolerance: float = 1e-06,
    max_distance: float | None = None,
    trim: float = 1.0,
    init: ArrayLike | None = None,
) -> Registration: ...
def knn(
    points: ArrayLike, k: int, include_self: bool = True
) -> tuple[NDArray[np.int64], NDArray[np.float32]]: ...
def knn_batch(
    clouds: _Clouds, k: int, include_self: bool = True
) -> list[tuple[NDArray[np.int64], NDArray[np.float32]]]: ...
def nearest(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]: ...
def read_point_cloud(path: str | os.PathLike[str]) -> PointCloud: ...
def read_point_cloud_bytes(
    data: bytes | bytearray | memoryview,
    name: str | os.PathLike[str],
    format: str | None = None,
) -> PointCloud: ...
def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...
def write_point_cloud(
    path: str | os.PathLike[str],
    points: ArrayLike | PointCloud,
    normals: ArrayLike | None = None,
    colors: ArrayLike | None = None,
    format: str | None = None,
) -> None: ...
def densify(
    centers: ArrayLike,
    normals: ArrayLike,
    sigma: ArrayLike,
    grid_size: int = 4,
    side: float = 0.1,
) -> NDArray[np.float32]: ...
def load_mesh(path: str | os.PathLike[str]) -> Mesh: ...
def save_mesh(path: str | os.PathLike[str], mesh: Mesh) -> None: ...
def shape_categories() -> list[str]: ...
def procedural_shape(category: str, seed: int = 0) -> Mesh: ...
def sample_surface(mesh: Mesh, n: int = 16384, seed: int = 0) -> PointCloud: ...
def scan(
    mesh: Mesh,
    views: int = 8,
    noise: str = "realistic",
    seed: int = 0,
    width: int = 160,
    height: int = 120,
    focal: float | None = None,
    distance: float | None = None,
    elevation: tuple[float, float] | None = None,
    up: Sequence[float] | None = None,
    units: str | float | None = None,
) -> list[View]: ...
def depth_to_points(
    depth: ArrayLike,
    intrinsics: Sequence[float] | NDArray[np.floating],
    depth_scale: float = 1000.0,
    mask: ArrayLike | None = None,
) -> NDArray[np.float32]: ...
def read_depth_png(path: str | os.PathLike[str]) -> NDArray[np.uint16]: ...
