//! Exact k-nearest neighbours: the graph build of the paper's §3.1.1 and the cross-cloud
//! nearest-point queries that Chamfer distance and ICP reuse.
//!
//! - [`knn`] / [`knn_batch`]: for every point of a cloud, its `k` nearest points of the same
//!   cloud, nearest first. With [`KnnOptions::include_self`] (the default, as GASCN's self-loops
//!   need) column 0 is the point itself and columns `1..k` its `k − 1` nearest *other* points.
//! - [`nearest`] / [`knn_cross`]: for every point of cloud A, its nearest (or `k` nearest)
//!   points of cloud B.
//! - [`KdIndex`]: a built tree over one cloud, for callers that query it repeatedly (ICP).
//! - [`tensor`]: the same queries on libtorch tensors, on the tensors' own device.
//!
//! Results are exact and deterministic: ties in distance are broken by the smaller index, so
//! the output does not depend on thread count or tree layout, and equals the brute-force
//! reference in [`brute`] bit for bit. Squared distances are computed in `f32` as
//! `dx² + dy² + dz²` (the kd-tree's own formula); [`Nearest::distances`] are recomputed in `f64`.

pub mod brute;
mod cells;
mod kdtree;
pub mod tensor;

pub use kdtree::KdIndex;

use crate::cloud::{validate, Point3};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Options of [`knn`] and [`knn_batch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KnnOptions {
    /// Put each point itself in column 0 (a graph self-loop) and fill the other `k − 1`
    /// columns with its nearest other points. When `false`, all `k` columns are other points.
    /// Default `true`.
    pub include_self: bool,
}

impl Default for KnnOptions {
    fn default() -> Self {
        KnnOptions { include_self: true }
    }
}

/// A kNN table: for each of `N` query points, `k` neighbour indices and squared distances,
/// nearest first (row-major `[N, k]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbours {
    k: usize,
    indices: Vec<u32>,
    sq_dists: Vec<f32>,
}

impl Neighbours {
    pub(crate) fn from_parts(k: usize, indices: Vec<u32>, sq_dists: Vec<f32>) -> Self {
        debug_assert_eq!(indices.len(), sq_dists.len());
        Neighbours {
            k,
            indices,
            sq_dists,
        }
    }

    /// Neighbours per point.
    #[must_use]
    pub fn k(&self) -> usize {
        self.k
    }

    /// Number of query points `N`.
    #[must_use]
    pub fn len(&self) -> usize {
        self.indices.len().checked_div(self.k).unwrap_or(0)
    }

    /// Whether there are no query points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// Neighbour indices, row-major `[N, k]`.
    #[must_use]
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// Squared Euclidean distances, row-major `[N, k]`, in the input's units squared.
    #[must_use]
    pub fn sq_dists(&self) -> &[f32] {
        &self.sq_dists
    }

    /// Row `i`: `(indices, squared distances)` of query point `i`.
    ///
    /// # Panics
    /// When `i >= self.len()`.
    #[must_use]
    pub fn row(&self, i: usize) -> (&[u32], &[f32]) {
        let r = i * self.k..(i + 1) * self.k;
        (&self.indices[r.clone()], &self.sq_dists[r])
    }

    /// `(k, indices, sq_dists)`, consuming the table.
    #[must_use]
    pub fn into_parts(self) -> (usize, Vec<u32>, Vec<f32>) {
        (self.k, self.indices, self.sq_dists)
    }
}

/// Nearest point of a target cloud for every point of a query cloud.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Nearest {
    /// Index into the target cloud of each query point's nearest point, `[N]`.
    pub indices: Vec<u32>,
    /// Euclidean distance to it, recomputed in `f64` from the `f32` coordinates, `[N]`.
    pub distances: Vec<f64>,
}

pub(crate) fn check_k(k: usize, n: usize, include_self: bool, what: &str) -> Result<()> {
    if k == 0 {
        return Err(Error::invalid("k", "k must be at least 1"));
    }
    let max = if include_self { n } else { n.saturating_sub(1) };
    if k > max {
        let why = if include_self {
            format!("k = {k} but {what} has only {n} points")
        } else {
            format!(
                "k = {k} other points requested but {what} has only {n} points (itself excluded)"
            )
        };
        return Err(Error::invalid("k", why));
    }
    Ok(())
}

/// The `k` nearest points of `points` to each of its points, nearest first.
///
/// Exact and deterministic (ties broken by index); parallel over points.
///
/// # Errors
/// [`Error::EmptyCloud`], [`Error::NonFinite`], or [`Error::InvalidArgument`] when `k = 0` or
/// `k` exceeds the points available (`N` with self, `N − 1` without).
///
/// # Example
/// ```
/// use gascn_core::knn::{knn, KnnOptions};
/// let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
/// let nb = knn(&pts, 2, &KnnOptions::default())?;
/// assert_eq!(nb.row(2).0, &[2, 1]); // itself, then its nearest other point
/// assert!((nb.row(2).1[1] - 4.0).abs() < 1e-6);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn knn(points: &[Point3], k: usize, opts: &KnnOptions) -> Result<Neighbours> {
    validate(points, "points")?;
    check_k(k, points.len(), opts.include_self, "the cloud")?;
    Ok(cells::self_knn(points, k, opts.include_self))
}

/// [`knn`] for a batch of clouds (each may have its own size), parallel over clouds and points.
///
/// # Errors
/// As [`knn`], for the first cloud that fails; the message names its position in the batch.
pub fn knn_batch(clouds: &[&[Point3]], k: usize, opts: &KnnOptions) -> Result<Vec<Neighbours>> {
    for (b, c) in clouds.iter().enumerate() {
        let what = format!("cloud {b} of the batch");
        validate(c, &what)?;
        check_k(k, c.len(), opts.include_self, &what)?;
    }
    Ok(clouds
        .par_iter()
        .map(|c| cells::self_knn(c, k, opts.include_self))
        .collect())
}

/// For each point of `query`, its nearest point in `target` (ties: the smallest index).
///
/// # Errors
/// [`Error::EmptyCloud`] or [`Error::NonFinite`] for either cloud.
///
/// # Example
/// ```
/// use gascn_core::knn::nearest;
/// let a = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
/// let b = [[0.0, 0.5, 0.0], [2.0, 0.0, 0.25]];
/// let nn = nearest(&a, &b)?;
/// assert_eq!(nn.indices, vec![0, 1]);
/// assert!((nn.distances[1] - 0.25).abs() < 1e-12);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn nearest(query: &[Point3], target: &[Point3]) -> Result<Nearest> {
    validate(query, "query")?;
    validate(target, "target")?;
    Ok(cells::nearest(query, target))
}

/// For each point of `query`, its `k` nearest points in `target`, nearest first.
///
/// # Errors
/// Empty or non-finite clouds; `k = 0` or `k > target.len()`.
pub fn knn_cross(query: &[Point3], target: &[Point3], k: usize) -> Result<Neighbours> {
    validate(query, "query")?;
    validate(target, "target")?;
    check_k(k, target.len(), true, "the target cloud")?;
    Ok(KdIndex::build_unchecked(target).knn_unchecked(query, k))
}

pub(crate) fn nearest_unchecked(query: &[Point3], target: &[Point3]) -> Nearest {
    cells::nearest(query, target)
}

/// Squared Euclidean distance in `f32`, in the kd-tree's own evaluation order.
#[inline]
#[must_use]
pub fn sq_dist(a: &Point3, b: &Point3) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// Euclidean distance in `f64` (exact up to the `f32` inputs).
#[inline]
#[must_use]
pub fn dist_f64(a: &Point3, b: &Point3) -> f64 {
    let d = |i: usize| f64::from(a[i]) - f64::from(b[i]);
    (d(0) * d(0) + d(1) * d(1) + d(2) * d(2)).sqrt()
}

#[cfg(test)]
mod tests;
