//! Neighbour queries on libtorch tensors, run on the tensors' own device (CUDA or CPU) with no
//! copy to the host: the device path of the kd-tree queries, for use inside the model (the
//! encoder's kNN graph, the decoder's coarse-point graph) and for batched GPU metrics.
//!
//! Exact: distances are evaluated by direct differences (`cdist` without the matrix-multiply
//! expansion, which loses accuracy far from the origin), in row chunks that bound memory to
//! about [`CHUNK_ELEMENTS`] distances at a time. Ties are broken in libtorch's unspecified
//! order, unlike the CPU path. Not differentiable (indices are discrete); gather the points with
//! the returned indices to get gradients.

use crate::error::{Error, Result};
use tch::{Kind, Tensor};

/// Upper bound on the `[B, rows, M]` distance block computed at once.
pub const CHUNK_ELEMENTS: i64 = 1 << 25;

/// Checks `t` is `[B, N, 3]` floating point and returns `(B, N)`.
pub(crate) fn check_bn3(t: &Tensor, name: &'static str) -> Result<(i64, i64)> {
    let size = t.size();
    let float = matches!(
        t.kind(),
        Kind::Float | Kind::Double | Kind::Half | Kind::BFloat16
    );
    if size.len() != 3 || size[2] != 3 || !float {
        return Err(Error::Shape {
            name,
            expected: "[B, N, 3] floating point".into(),
            got: format!("{size:?} {:?}", t.kind()),
        });
    }
    if size[0] == 0 || size[1] == 0 {
        return Err(Error::EmptyCloud {
            what: format!("tensor `{name}` {size:?}"),
        });
    }
    Ok((size[0], size[1]))
}

/// Squared distances `[B, rows, M]` from `query` rows `start..start+len` to all of `target`.
fn sq_block(query: &Tensor, target: &Tensor, start: i64, len: i64) -> Result<Tensor> {
    let q = query.f_narrow(1, start, len)?;
    // compute_mode 2 = "donot_use_mm_for_euclid_dist": exact differences.
    Ok(Tensor::f_cdist(&q, target, 2.0, Some(2))?.f_square()?)
}

fn rows_per_chunk(b: i64, m: i64) -> i64 {
    (CHUNK_ELEMENTS / (b * m).max(1)).max(1)
}

/// The kNN graph of each cloud of a batch over itself.
///
/// Column 0 is the point itself when `include_self` (the paper's self-loop), as in
/// [`super::knn`].
///
/// # Shapes
/// `points [B, N, 3]` → `(indices [B, N, k] int64, sq_dists [B, N, k])` on `points`' device.
///
/// # Errors
/// [`Error::Shape`] for a wrong shape or dtype, [`Error::InvalidArgument`] for a bad `k`,
/// [`Error::Torch`] from libtorch.
pub fn knn(points: &Tensor, k: usize, include_self: bool) -> Result<(Tensor, Tensor)> {
    let (b, n) = check_bn3(points, "points")?;
    super::check_k(k, n as usize, include_self, "the cloud")?;
    let k = k as i64;
    let p = points.f_detach()?;
    let step = rows_per_chunk(b, n);
    let (mut idx, mut d2) = (Vec::new(), Vec::new());
    let mut start = 0;
    while start < n {
        let len = step.min(n - start);
        let mut block = sq_block(&p, &p, start, len)?;
        // The point itself: forced first (−1 sorts before any distance) or excluded (+inf).
        let rows = Tensor::f_arange_start(start, start + len, (Kind::Int64, p.device()))?;
        let own = rows.f_view([1, len, 1])?.f_expand([b, len, 1], false)?;
        let mark = if include_self { -1.0 } else { f64::INFINITY };
        block = block.f_scatter_value(2, &own, mark)?;
        let (v, i) = block.f_topk(k, 2, false, true)?;
        idx.push(i);
        d2.push(if include_self { v.f_clamp_min(0.0)? } else { v });
        start += len;
    }
    Ok((Tensor::f_cat(&idx, 1)?, Tensor::f_cat(&d2, 1)?))
}

/// For every query point, the nearest target point of the same batch element.
///
/// # Shapes
/// `query [B, N, 3]`, `target [B, M, 3]` → `(indices [B, N] int64, sq_dists [B, N])`.
///
/// # Errors
/// As [`knn`]; also when the batch sizes differ.
pub fn nearest(query: &Tensor, target: &Tensor) -> Result<(Tensor, Tensor)> {
    let (b, n) = check_bn3(query, "query")?;
    let (bt, m) = check_bn3(target, "target")?;
    if b != bt {
        return Err(Error::Shape {
            name: "target",
            expected: format!("batch size {b} as the query"),
            got: format!("{bt}"),
        });
    }
    let (q, t) = (query.f_detach()?, target.f_detach()?);
    let step = rows_per_chunk(b, m);
    let (mut idx, mut d2) = (Vec::new(), Vec::new());
    let mut start = 0;
    while start < n {
        let len = step.min(n - start);
        let (v, i) = sq_block(&q, &t, start, len)?.f_min_dim(2, false)?;
        idx.push(i);
        d2.push(v);
        start += len;
    }
    Ok((Tensor::f_cat(&idx, 1)?, Tensor::f_cat(&d2, 1)?))
}
