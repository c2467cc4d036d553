"""GASCN shape completion, on NumPy arrays.

:class:`Completer` completes partial scans with a trained model (a default model is bundled)
into :class:`Completion` clouds with normals, in the input's units and frame;
:func:`evaluate` scores a completion against the ground truth. Also: exact k-nearest
neighbours, Chamfer distance and F-score, point-cloud files (PLY, PCD, NPY,
XYZ), triangle meshes (OBJ, PLY, OFF, STL) and surface sampling, PCN's virtual depth camera
(:func:`scan`), back-projection of depth images and the adaptive-grid densification of the
GASCN paper (§3.2.2–3.2.3), implemented in Rust (``gascn-core``) and run with the GIL
released.

Point arrays are (N, 3), float32 or float64, in any memory layout; coordinates are processed
in float32 with float64 accumulation. Errors are subclasses of :class:`GascnError` (and of
``ValueError`` or ``RuntimeError``); file-system failures raise the usual ``OSError``
subclasses (``FileNotFoundError``, ...).

>>> import numpy as np, gascn
>>> a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
>>> gascn.chamfer_distance(a, a + [0.0, 0.0, 0.5])
0.5
"""

from gascn._gascn import (
    ChamferResult,
    Completer,
    Completion,
    EmptyCloudError,
    FormatError,
    GascnError,
    InvalidArgumentError,
    Mesh,
    NonFiniteError,
    PointCloud,
    Registration,
    ShapeError,
    TorchError,
    UnsupportedError,
    View,
    __version__,
    chamfer,
    chamfer_distance,
    densify,
    depth_to_points,
    evaluate,
    f_score,
    get_num_threads,
    icp,
    knn,
    knn_batch,
    load_mesh,
    metrics,
    metrics_batch,
    nearest,
    procedural_shape,
    read_depth_png,
    read_point_cloud,
    read_point_cloud_bytes,
    sample_surface,
    save_mesh,
    scan,
    set_num_threads,
    shape_categories,
    write_point_cloud,
)

__all__ = [
    "ChamferResult",
    "Completer",
    "Completion",
    "EmptyCloudError",
    "FormatError",
    "GascnError",
    "InvalidArgumentError",
    "Mesh",
    "NonFiniteError",
    "PointCloud",
    "Registration",
    "ShapeError",
    "TorchError",
    "UnsupportedError",
    "View",
    "__version__",
    "chamfer",
    "chamfer_distance",
    "densify",
    "depth_to_points",
    "evaluate",
    "f_score",
    "get_num_threads",
    "icp",
    "knn",
    "knn_batch",
    "load_mesh",
    "metrics",
    "metrics_batch",
    "nearest",
    "procedural_shape",
    "read_depth_png",
    "read_point_cloud",
    "read_point_cloud_bytes",
    "sample_surface",
    "save_mesh",
    "scan",
    "set_num_threads",
    "shape_categories",
    "write_point_cloud",
]
