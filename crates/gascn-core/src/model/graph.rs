//! Graph building for a padded batch (§3.1.1): the kNN graph with self-loops of each cloud,
//! with padded rows excluded, and the gathers and masked max-pools the layers need.
//!
//! A batch is `[B, N, 3]` with `lengths[b]` valid points at the front of cloud `b`; rows
//! `lengths[b]..N` are padding. Valid points only ever have valid neighbours of their own
//! cloud; padded rows get themselves as every neighbour (so they index nothing foreign) and are
//! masked out of every max-pool, so padding cannot change any output.
//!
//! On the CPU the graph comes from the exact kd-tree/cell-grid search ([`crate::knn::knn_batch`],
//! one cloud per rayon task, ties by index); on CUDA from [`crate::knn::tensor::knn`], per
//! cloud on its valid prefix, so the coordinates never leave the device. Indices carry no
//! gradient.

use crate::error::{Error, Result};
use crate::knn::{self, KnnOptions};
use crate::Point3;
use tch::{Device, Kind, Tensor};

/// A kNN graph over a batch: for every node its `K` neighbours, column 0 itself.
#[derive(Debug)]
pub struct Graph {
    /// `[B, N, K]` int64 neighbour indices within each cloud.
    pub indices: Tensor,
    /// The same indices offset by `b·N` and flattened, `[B·N·K]`, for gathers from `[B·N, D]`.
    flat: Tensor,
    b: i64,
    n: i64,
    k: i64,
}

impl Graph {
    /// Wraps `[B, N, K]` int64 indices.
    ///
    /// # Errors
    /// [`Error::Shape`] when `indices` is not a rank-3 int64 tensor.
    pub fn from_indices(indices: Tensor) -> Result<Graph> {
        let size = indices.size();
        let &[b, n, k] = size.as_slice() else {
            return Err(Error::Shape {
                name: "indices",
                expected: "[B, N, K] int64".into(),
                got: format!("{size:?}"),
            });
        };
        if indices.kind() != Kind::Int64 {
            return Err(Error::Shape {
                name: "indices",
                expected: "[B, N, K] int64".into(),
                got: format!("{:?}", indices.kind()),
            });
        }
        let offsets = Tensor::f_arange(b, (Kind::Int64, indices.device()))?
            .f_mul_scalar(n)?
            .f_view([b, 1, 1])?;
        let flat = indices.f_add(&offsets)?.f_reshape([-1])?;
        Ok(Graph {
            indices,
            flat,
            b,
            n,
            k,
        })
    }

    /// `K`, the neighbourhood size including the self-loop.
    #[must_use]
    pub fn k(&self) -> i64 {
        self.k
    }

    /// The features of every node's neighbours.
    ///
    /// # Shapes
    /// `x [B, N, D] -> [B, N, K, D]`; `x [B, N] -> [B, N, K]`.
    ///
    /// # Errors
    /// [`Error::Shape`] when `x`'s leading dimensions are not `[B, N]`.
    pub fn gather(&self, x: &Tensor) -> Result<Tensor> {
        let size = x.size();
        if size.len() < 2 || size[0] != self.b || size[1] != self.n {
            return Err(Error::Shape {
                name: "x",
                expected: format!("[{}, {}, ...]", self.b, self.n),
                got: format!("{size:?}"),
            });
        }
        let rest = &size[2..];
        let flat_x = x.f_reshape([&[self.b * self.n][..], rest].concat())?;
        let g = flat_x.f_index_select(0, &self.flat)?;
        Ok(g.f_reshape([&[self.b, self.n, self.k][..], rest].concat())?)
    }
}

/// Checks `lengths` against a batch `[B, N, 3]` and returns them (all `N` for `None`).
///
/// # Errors
/// [`Error::InvalidArgument`] when there are not `B` lengths, or one is above `N` or below
/// `min_points`.
pub fn check_lengths(lengths: Option<&[i64]>, b: i64, n: i64, min_points: i64) -> Result<Vec<i64>> {
    let lens = match lengths {
        None => vec![n; b as usize],
        Some(l) => {
            if l.len() as i64 != b {
                return Err(Error::invalid(
                    "lengths",
                    format!("{} lengths for a batch of {b} clouds", l.len()),
                ));
            }
            l.to_vec()
        }
    };
    for (i, &l) in lens.iter().enumerate() {
        if l > n {
            return Err(Error::invalid(
                "lengths",
                format!("cloud {i} claims {l} points but the batch holds {n} per cloud"),
            ));
        }
        if l < min_points {
            return Err(Error::invalid(
                "lengths",
                format!(
                    "cloud {i} has {l} points; the model needs at least {min_points} \
                     (k + 1: each point and its k neighbours)"
                ),
            ));
        }
    }
    Ok(lens)
}

/// The `[B, N]` bool validity mask of `lengths`, or `None` when every row is valid.
///
/// # Errors
/// [`Error::Torch`] from libtorch.
pub fn valid_mask(lengths: &[i64], n: i64, device: Device) -> Result<Option<Tensor>> {
    if lengths.iter().all(|&l| l == n) {
        return Ok(None);
    }
    let b = lengths.len() as i64;
    let lens = Tensor::f_from_slice(lengths)?
        .f_to(device)?
        .f_view([b, 1])?;
    let rows = Tensor::f_arange(n, (Kind::Int64, device))?.f_view([1, n])?;
    Ok(Some(rows.f_lt_tensor(&lens)?))
}

/// Max over the points of each cloud, ignoring padded rows (filled with −∞ first).
///
/// # Shapes
/// `x [B, N, D]`, `mask [B, N]` bool → `[B, D]`.
///
/// # Errors
/// [`Error::Torch`] from libtorch.
pub fn masked_max(x: &Tensor, mask: Option<&Tensor>) -> Result<Tensor> {
    let x = match mask {
        None => x.shallow_clone(),
        Some(m) => x.f_masked_fill(&m.f_logical_not()?.f_unsqueeze(-1)?, f64::NEG_INFINITY)?,
    };
    Ok(x.f_amax([1i64].as_slice(), false)?)
}

/// The kNN graph with self-loops (`k` neighbours + the point itself, column 0) of every cloud's
/// valid prefix.
///
/// # Shapes
/// `points [B, N, 3]` float → `[B, N, k + 1]` int64 on `points`' device.
///
/// # Errors
/// [`Error::InvalidArgument`] when a length is below `k + 1`; [`Error::NonFinite`] for a
/// non-finite valid point (CPU path); [`Error::Torch`] from libtorch.
pub fn knn_graph(points: &Tensor, lengths: &[i64], k: usize) -> Result<Graph> {
    let (b, n) = knn::tensor::check_bn3(points, "points")?;
    let cols = k + 1;
    check_lengths(Some(lengths), b, n, cols as i64)?;
    let device = points.device();
    let indices = if device == Device::Cpu {
        cpu_graph(points, lengths, cols, b, n)?
    } else {
        device_graph(points, lengths, cols, n)?
    };
    Graph::from_indices(indices)
}

/// CPU path: copy the detached coordinates out once, search each cloud in parallel.
fn cpu_graph(points: &Tensor, lengths: &[i64], cols: usize, b: i64, n: i64) -> Result<Tensor> {
    let flat = points
        .f_detach()?
        .f_to_kind(Kind::Float)?
        .f_contiguous()?
        .f_reshape([-1])?;
    let coords = Vec::<f32>::try_from(&flat)?;
    let pts: Vec<Point3> = coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let clouds: Vec<&[Point3]> = (0..b as usize)
        .map(|i| {
            let start = i * n as usize;
            &pts[start..start + lengths[i] as usize]
        })
        .collect();
    let tables = knn::knn_batch(&clouds, cols, &KnnOptions { include_self: true })?;
    let mut out = Vec::with_capacity((b * n) as usize * cols);
    for (table, &len) in tables.iter().zip(lengths) {
        out.extend(table.indices().iter().map(|&j| i64::from(j)));
        // Padded rows: themselves in every column.
        for i in len..n {
            out.extend(std::iter::repeat_n(i, cols));
        }
    }
    Ok(Tensor::f_from_slice(&out)?.f_view([b, n, cols as i64])?)
}

/// Device path: [`knn::tensor::knn`] on each valid prefix, padded rows pointing at themselves.
fn device_graph(points: &Tensor, lengths: &[i64], cols: usize, n: i64) -> Result<Tensor> {
    let device = points.device();
    let p = points.f_detach()?;
    if lengths.iter().all(|&l| l == n) {
        return Ok(knn::tensor::knn(&p, cols, true)?.0);
    }
    let mut parts = Vec::with_capacity(lengths.len());
    for (i, &len) in lengths.iter().enumerate() {
        let cloud = p.f_narrow(0, i as i64, 1)?.f_narrow(1, 0, len)?;
        let (idx, _) = knn::tensor::knn(&cloud, cols, true)?; // [1, len, cols]
        let own = Tensor::f_arange_start(len, n, (Kind::Int64, device))?
            .f_view([1, n - len, 1])?
            .f_expand([1, n - len, cols as i64], false)?;
        parts.push(Tensor::f_cat(&[idx, own], 1)?);
    }
    Ok(Tensor::f_cat(&parts, 0)?)
}
