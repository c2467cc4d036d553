//! The adaptive grid densification (paper §3.2.2–3.2.3).

use crate::array::{per_point, points, points_out};
use crate::error::IntoPyResult;
use crate::knn::count;
use gascn_core::grid::{self, GridConfig};
use numpy::PyArray2;
use pyo3::prelude::*;

/// Densifies coarse points into adaptive-grid patches (GASCN §3.2.2–3.2.3).
///
/// Each coarse point ``p`` with normal ``n`` and scale ``σ`` becomes a ``g × g`` square patch
/// (``g = grid_size``) of side ``σ·side`` centred at ``p`` in the plane through ``p``
/// orthogonal to ``n``: the grid ``linspace(-side/2, side/2, g)²`` is scaled by ``σ``,
/// rotated from ``z`` onto ``n`` (Rodrigues) and translated to ``p``.
///
/// Args:
///     centers: float array of shape (M, 3).
///     normals: float array of shape (M, 3); need not be unit length.
///     sigma: per-point scale factors, shape (M,) or (M, 1), or one number for all;
///         non-negative.
///     grid_size: ``g``, samples per axis (≥ 1).
///     side: ``l``, the patch side before scaling (positive).
///
/// Returns:
///     float32 array of shape (M·g², 3), point-major: the g² samples of center 0 first, each
///     patch row-major over ``meshgrid(x, y, indexing="ij")``.
///
/// Raises:
///     ShapeError: an array has the wrong shape or dtype.
///     InvalidArgumentError: mismatched lengths, a zero normal, a negative σ, ``grid_size``
///         < 1 or ``side`` ≤ 0.
///     NonFiniteError: a NaN/inf center or normal coordinate.
#[pyfunction]
#[pyo3(signature = (centers, normals, sigma, grid_size = 4, side = 0.1))]
pub(crate) fn densify<'py>(
    py: Python<'py>,
    centers: &Bound<'py, PyAny>,
    normals: &Bound<'py, PyAny>,
    sigma: &Bound<'py, PyAny>,
    grid_size: i64,
    side: f64,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let c = points(centers, "centers")?;
    let n = points(normals, "normals")?;
    let s = per_point(sigma, "sigma", c.len())?;
    #[allow(clippy::cast_possible_truncation)]
    let cfg = GridConfig {
        size: count(grid_size, "grid_size")?,
        side: side as f32,
    };
    let dense = py.detach(|| grid::densify(&c, &n, &s, &cfg)).py()?;
    points_out(py, dense)
}
