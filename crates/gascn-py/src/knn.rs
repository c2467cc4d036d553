//! Exact k-nearest neighbours and nearest-point queries.

use crate::array::{indices_i64, points, table};
use crate::error::{core_err, IntoPyResult};
use gascn_core::knn::{self as core_knn, KnnOptions, Neighbours};
use gascn_core::{Error, Point3};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

type KnnArrays<'py> = (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray2<f32>>);
type NearestArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<i64>>);

/// A count argument taken as a Python int: negative values are an `InvalidArgumentError`
/// (not the `OverflowError` an unsigned extraction would raise).
pub(crate) fn count(value: i64, name: &'static str) -> PyResult<usize> {
    usize::try_from(value).map_err(|_| {
        core_err(Error::invalid(
            name,
            format!("{value}: must not be negative"),
        ))
    })
}

/// The table as numpy arrays, built with the GIL held from parts prepared without it.
fn arrays(
    py: Python<'_>,
    (n, k, idx, d): (usize, usize, Vec<i64>, Vec<f32>),
) -> PyResult<KnnArrays<'_>> {
    Ok((table(py, idx, n, k)?, table(py, d, n, k)?))
}

fn parts(nb: Neighbours) -> (usize, usize, Vec<i64>, Vec<f32>) {
    let n = nb.len();
    let (k, idx, d) = nb.into_parts();
    (n, k, indices_i64(&idx), d)
}

/// The ``k`` nearest points of ``points`` to each of its points, nearest first.
///
/// Exact (kd-tree, float32 squared distances ``dx² + dy² + dz²``) and deterministic: ties
/// are broken by the smaller index. Runs in parallel with the GIL released.
///
/// Args:
///     points: float32/float64 array of shape (N, 3), any memory layout.
///     k: neighbours per point, 1 ≤ k ≤ N (≤ N − 1 without ``include_self``).
///     include_self: put each point itself in column 0 (a graph self-loop, GASCN's default)
///         and its ``k − 1`` nearest other points after it; when False, all ``k`` columns
///         are other points.
///
/// Returns:
///     ``(indices, sq_dists)``: int64 (N, k) neighbour indices and float32 (N, k) squared
///     Euclidean distances.
///
/// Raises:
///     ShapeError: ``points`` is not an (N, 3) float array.
///     EmptyCloudError, NonFiniteError: the cloud is empty or has a NaN/inf coordinate.
///     InvalidArgumentError: ``k`` is 0, negative or larger than the cloud allows.
#[pyfunction]
#[pyo3(signature = (points, k, include_self = true))]
pub(crate) fn knn<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    k: i64,
    include_self: bool,
) -> PyResult<KnnArrays<'py>> {
    let pts = crate::array::points(points, "points")?;
    let k = count(k, "k")?;
    let opts = KnnOptions { include_self };
    let p = py
        .detach(|| core_knn::knn(&pts, k, &opts).map(parts))
        .py()?;
    arrays(py, p)
}

/// :func:`knn` for a list of clouds (each may have its own size), in parallel over clouds.
///
/// Returns:
///     One ``(indices, sq_dists)`` tuple per cloud, in order.
///
/// Raises:
///     As :func:`knn`, for the first bad cloud (the message names its position).
#[pyfunction]
#[pyo3(signature = (clouds, k, include_self = true))]
pub(crate) fn knn_batch<'py>(
    py: Python<'py>,
    clouds: Vec<Bound<'py, PyAny>>,
    k: i64,
    include_self: bool,
) -> PyResult<Vec<KnnArrays<'py>>> {
    let clouds: Vec<Vec<Point3>> = clouds
        .iter()
        .enumerate()
        .map(|(i, c)| points(c, &format!("clouds[{i}]")))
        .collect::<PyResult<_>>()?;
    let k = count(k, "k")?;
    let opts = KnnOptions { include_self };
    let tables = py
        .detach(|| {
            let refs: Vec<&[Point3]> = clouds.iter().map(Vec::as_slice).collect();
            core_knn::knn_batch(&refs, k, &opts)
                .map(|v| v.into_iter().map(parts).collect::<Vec<_>>())
        })
        .py()?;
    tables.into_iter().map(|p| arrays(py, p)).collect()
}

/// For each point of ``a``, its nearest point of ``b``.
///
/// Returns:
///     ``(distances, indices)``: float64 (N,) Euclidean distances (evaluated in float64 from
///     the float32 coordinates) and int64 (N,) indices into ``b``; ties go to the smaller
///     index.
///
/// Raises:
///     ShapeError, EmptyCloudError, NonFiniteError: for either cloud (``a`` is called the
///     query, ``b`` the target in messages).
#[pyfunction]
pub(crate) fn nearest<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<NearestArrays<'py>> {
    let (a, b) = (points(a, "a")?, points(b, "b")?);
    let (d, i) = py
        .detach(|| core_knn::nearest(&a, &b).map(|nn| (nn.distances, indices_i64(&nn.indices))))
        .py()?;
    Ok((PyArray1::from_vec(py, d), PyArray1::from_vec(py, i)))
}
