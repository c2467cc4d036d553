//! Differentiable Chamfer distances on libtorch tensors: the training loss of the paper's
//! Eq. 16–17, and batched GPU metrics with the same definitions as the CPU path.
//!
//! Two stages:
//!
//! 1. **Index search, without gradient** ([`nearest_indices`]), dispatched by
//!    [`NeighbourSearch`]. On CPU tensors ([`NeighbourSearch::Auto`], the default) the detached
//!    coordinates are copied to the host as `f32` and every batch element is searched with the
//!    crate's exact cell-grid / kd-tree kernel ([`crate::knn::nearest`]), both directions and all
//!    batch elements in parallel (rayon); ties go to the smaller index. On CUDA (and other
//!    devices) the chunked brute force [`crate::knn::tensor::nearest`] runs on the device, with
//!    no host round trip and no distance block larger than
//!    [`crate::knn::tensor::CHUNK_ELEMENTS`].
//! 2. **Distances, with gradient**: the matched points are gathered and the distances
//!    recomputed by autograd ops in the inputs' dtype, so gradients flow to both clouds (a
//!    subgradient where the matches change, as in every Chamfer implementation). At a zero
//!    distance (exact duplicates across the clouds) the gradient is 0, never NaN.
//!
//! The host search evaluates distances in `f32`: for `f64` inputs, two candidates whose
//! distances differ by less than `f32` rounding may be ordered differently from an `f64`
//! search; the returned distance is still the exact `f64` distance to the chosen point.

use crate::cloud::Point3;
use crate::error::{Error, Result};
use crate::knn;
use crate::knn::tensor::check_bn3;
use rayon::prelude::*;
use tch::{Device, Kind, Tensor};

/// How [`nearest_indices`] finds nearest neighbours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NeighbourSearch {
    /// [`NeighbourSearch::KdTree`] for CPU tensors, [`NeighbourSearch::Brute`] otherwise
    /// (CUDA). The default.
    #[default]
    Auto,
    /// The host cell-grid / kd-tree kernel ([`crate::knn::nearest`]), parallel over the batch
    /// and both directions. Tensors on another device are copied to the host for the search and
    /// the indices copied back.
    KdTree,
    /// The chunked `cdist` + `min` brute force ([`crate::knn::tensor::nearest`]) on the
    /// tensors' own device: `O(N · M)` work per batch element (`f16`/`bf16` searched in `f32`).
    Brute,
}

impl NeighbourSearch {
    /// The concrete search used for tensors on `device` (`Auto` resolved).
    #[must_use]
    pub fn resolve(self, device: Device) -> NeighbourSearch {
        match self {
            NeighbourSearch::Auto if device == Device::Cpu => NeighbourSearch::KdTree,
            NeighbourSearch::Auto => NeighbourSearch::Brute,
            other => other,
        }
    }
}

/// Options of [`nearest_distances_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DistanceOptions<'a> {
    /// How indices are found. Default [`NeighbourSearch::Auto`].
    pub search: NeighbourSearch,
    /// Return squared distances (gradient `2 · (q − t)`, no square root). Default `false`.
    pub squared: bool,
    /// Valid points per batch element of `pred` (`[B]`, each in `1..=N`): rows at and after
    /// `pred_len[b]` are padding. `None`: all `N` rows are valid.
    pub pred_len: Option<&'a [i64]>,
    /// Valid points per batch element of `gt` (`[B]`, each in `1..=M`). `None`: all valid.
    pub gt_len: Option<&'a [i64]>,
}

/// Valid lengths per batch element, checked against the tensor's `[B, N]`.
fn lengths(len: Option<&[i64]>, b: i64, n: i64, name: &'static str) -> Result<Option<Vec<i64>>> {
    let Some(len) = len else { return Ok(None) };
    if len.len() as i64 != b {
        return Err(Error::invalid(
            name,
            format!("{} lengths for a batch of {b}", len.len()),
        ));
    }
    if let Some((i, l)) = len.iter().enumerate().find(|(_, &l)| !(1..=n).contains(&l)) {
        return Err(Error::invalid(
            name,
            format!("length {l} of batch element {i} is outside 1..={n}"),
        ));
    }
    Ok(Some(len.to_vec()))
}

/// Checks both clouds and returns `(B, N, M)`.
fn check_pair(pred: &Tensor, gt: &Tensor) -> Result<(i64, i64, i64)> {
    let (b, n) = check_bn3(pred, "pred")?;
    let (bg, m) = check_bn3(gt, "gt")?;
    if b != bg {
        return Err(Error::Shape {
            name: "gt",
            expected: format!("batch size {b} as `pred`"),
            got: format!("{bg}"),
        });
    }
    if pred.device() != gt.device() {
        return Err(Error::Shape {
            name: "gt",
            expected: format!("device {:?} as `pred`", pred.device()),
            got: format!("{:?}", gt.device()),
        });
    }
    Ok((b, n, m))
}

/// The detached coordinates of `t [B, N, 3]` on the host, as `f32` points, row-major `[B·N]`.
fn host_points(t: &Tensor) -> Result<Vec<Point3>> {
    let flat = t
        .f_detach()?
        .f_to_device(Device::Cpu)?
        .f_to_kind(Kind::Float)?
        .f_contiguous()?;
    let numel = flat.numel();
    let mut pts = vec![[0.0f32; 3]; numel / 3];
    flat.f_copy_data(pts.as_flattened_mut(), numel)?;
    Ok(pts)
}

/// Indices by the host kernel: `[B, N]` and `[B, M]` int64 on `device`; padded rows get 0.
fn kd_indices(
    pred: &Tensor,
    gt: &Tensor,
    (b, n, m): (i64, i64, i64),
    pred_len: Option<&[i64]>,
    gt_len: Option<&[i64]>,
) -> Result<(Tensor, Tensor)> {
    let (p, g) = (host_points(pred)?, host_points(gt)?);
    let (nu, mu) = (n as usize, m as usize);
    let valid = |len: Option<&[i64]>, i: usize, full: usize| len.map_or(full, |l| l[i] as usize);
    let per_batch: Vec<Result<(Vec<u32>, Vec<u32>)>> = (0..b as usize)
        .into_par_iter()
        .map(|i| {
            let pi = &p[i * nu..i * nu + valid(pred_len, i, nu)];
            let gi = &g[i * mu..i * mu + valid(gt_len, i, mu)];
            let (ab, ba) = rayon::join(|| knn::nearest(pi, gi), || knn::nearest(gi, pi));
            Ok((ab?.indices, ba?.indices))
        })
        .collect();
    let (mut ab, mut ba) = (vec![0i64; b as usize * nu], vec![0i64; b as usize * mu]);
    for (i, r) in per_batch.into_iter().enumerate() {
        let (x, y) = r?;
        for (dst, &s) in ab[i * nu..].iter_mut().zip(&x) {
            *dst = i64::from(s);
        }
        for (dst, &s) in ba[i * mu..].iter_mut().zip(&y) {
            *dst = i64::from(s);
        }
    }
    let device = pred.device();
    Ok((
        Tensor::f_from_slice(&ab)?
            .f_view([b, n])?
            .f_to_device(device)?,
        Tensor::f_from_slice(&ba)?
            .f_view([b, m])?
            .f_to_device(device)?,
    ))
}

/// Indices by the device brute force, one direction: `[B, N]` int64; padded rows get 0.
/// `f16`/`bf16` coordinates are searched in `f32`.
fn brute_indices(
    q: &Tensor,
    t: &Tensor,
    q_len: Option<&[i64]>,
    t_len: Option<&[i64]>,
) -> Result<Tensor> {
    // Half-precision inputs are searched in f32 (CPU `cdist` has no bf16 kernel, and a
    // half-precision search would mis-order near neighbours).
    let search_kind = |x: &Tensor| -> Result<Tensor> {
        Ok(match x.kind() {
            Kind::Half | Kind::BFloat16 => x.f_to_kind(Kind::Float)?,
            _ => x.shallow_clone(),
        })
    };
    let (q, t) = (&search_kind(q)?, &search_kind(t)?);
    if q_len.is_none() && t_len.is_none() {
        return Ok(knn::tensor::nearest(q, t)?.0);
    }
    let (b, n) = (q.size()[0], q.size()[1]);
    let m = t.size()[1];
    let mut rows = Vec::with_capacity(b as usize);
    for i in 0..b {
        let qn = q_len.map_or(n, |l| l[i as usize]);
        let tm = t_len.map_or(m, |l| l[i as usize]);
        let qi = q.f_narrow(0, i, 1)?.f_narrow(1, 0, qn)?;
        let ti = t.f_narrow(0, i, 1)?.f_narrow(1, 0, tm)?;
        let (idx, _) = knn::tensor::nearest(&qi, &ti)?;
        rows.push(idx.f_constant_pad_nd([0, n - qn])?);
    }
    Ok(Tensor::f_cat(&rows, 0)?)
}

/// Nearest-neighbour indices both ways, without gradient.
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]` (any floating dtype, same device) →
/// `(idx_pred_to_gt [B, N], idx_gt_to_pred [B, M])`, int64 on the inputs' device:
/// `idx_pred_to_gt[b, i]` is the row of `gt[b]` nearest to `pred[b, i]`.
///
/// With [`NeighbourSearch::KdTree`] ties go to the smaller index; with
/// [`NeighbourSearch::Brute`] in libtorch's unspecified order.
///
/// # Errors
/// [`Error::Shape`] for wrong shapes or dtypes, mismatched batch sizes or devices;
/// [`Error::EmptyCloud`]; [`Error::NonFinite`] for a NaN or infinite coordinate (host search
/// only); [`Error::Torch`].
pub fn nearest_indices(
    pred: &Tensor,
    gt: &Tensor,
    search: NeighbourSearch,
) -> Result<(Tensor, Tensor)> {
    let dims = check_pair(pred, gt)?;
    indices(pred, gt, dims, search, None, None)
}

fn indices(
    pred: &Tensor,
    gt: &Tensor,
    dims: (i64, i64, i64),
    search: NeighbourSearch,
    pred_len: Option<&[i64]>,
    gt_len: Option<&[i64]>,
) -> Result<(Tensor, Tensor)> {
    let _guard = tch::no_grad_guard();
    match search.resolve(pred.device()) {
        NeighbourSearch::Brute => Ok((
            brute_indices(pred, gt, pred_len, gt_len)?,
            brute_indices(gt, pred, gt_len, pred_len)?,
        )),
        _ => kd_indices(pred, gt, dims, pred_len, gt_len),
    }
}

/// `q − t[idx]` per query row, `[B, N, 3]`, differentiable in `q` and `t`; padded rows are 0.
fn matched_diff(q: &Tensor, t: &Tensor, idx: &Tensor, len: Option<&[i64]>) -> Result<Tensor> {
    let gather_idx = idx.f_unsqueeze(-1)?.f_expand([-1, -1, 3], false)?;
    let matched = t.f_gather(1, &gather_idx, false)?; // [B, N, 3]
    let diff = q.f_sub(&matched)?;
    let Some(len) = len else { return Ok(diff) };
    let n = q.size()[1];
    let rows = Tensor::f_arange(n, (Kind::Int64, q.device()))?.f_view([1, n])?;
    let lens = Tensor::f_from_slice(len)?
        .f_to_device(q.device())?
        .f_view([-1, 1])?;
    let valid = rows.f_lt_tensor(&lens)?.f_unsqueeze(-1)?; // [B, N, 1]
                                                           // `where` sends no gradient to the padded rows, whatever their coordinates (even NaN).
    Ok(diff.f_where_self(&valid, &diff.f_zeros_like()?)?)
}

fn norm(diff: &Tensor, squared: bool) -> Result<Tensor> {
    Ok(if squared {
        diff.f_square()?
            .f_sum_dim_intlist([-1i64].as_slice(), false, None::<Kind>)?
    } else {
        // The norm's backward is defined as 0 at a zero difference (exact matches), not NaN.
        diff.f_norm_scalaropt_dim(2.0, [-1i64].as_slice(), false)?
    })
}

/// Per-point distances both ways, with gradient, under `opts` (search, squaring, padding).
///
/// Padded rows (see [`DistanceOptions::pred_len`]) are neither matched nor matched to, hold
/// distance 0 and receive no gradient; average with [`masked_mean`].
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]` → `(d_pred_to_gt [B, N], d_gt_to_pred [B, M])` in the
/// inputs' dtype and units (squared units when [`DistanceOptions::squared`]).
///
/// # Errors
/// As [`nearest_indices`]; [`Error::InvalidArgument`] for lengths that are not `B` values in
/// `1..=N` (`1..=M`).
pub fn nearest_distances_with(
    pred: &Tensor,
    gt: &Tensor,
    opts: &DistanceOptions<'_>,
) -> Result<(Tensor, Tensor)> {
    let dims @ (b, n, m) = check_pair(pred, gt)?;
    let pred_len = lengths(opts.pred_len, b, n, "pred_len")?;
    let gt_len = lengths(opts.gt_len, b, m, "gt_len")?;
    let (pl, gl) = (pred_len.as_deref(), gt_len.as_deref());
    let (idx_ab, idx_ba) = indices(pred, gt, dims, opts.search, pl, gl)?;
    let d_ab = norm(&matched_diff(pred, gt, &idx_ab, pl)?, opts.squared)?;
    let d_ba = norm(&matched_diff(gt, pred, &idx_ba, gl)?, opts.squared)?;
    Ok((d_ab, d_ba))
}

/// Per-point Euclidean distances both ways, with gradient ([`NeighbourSearch::Auto`]).
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]` → `(d_pred_to_gt [B, N], d_gt_to_pred [B, M])`,
/// unsquared, in the inputs' dtype and units.
///
/// # Errors
/// As [`nearest_indices`].
pub fn nearest_distances(pred: &Tensor, gt: &Tensor) -> Result<(Tensor, Tensor)> {
    nearest_distances_with(pred, gt, &DistanceOptions::default())
}

/// [`nearest_distances`] on padded batches: `pred_len[b]` / `gt_len[b]` rows of element `b`
/// are valid, the rest padding. Padded rows neither match nor are matched, hold 0 and get no
/// gradient; [`masked_mean`] averages over the valid points only.
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]`, lengths `[B]` → `([B, N], [B, M])`.
///
/// # Errors
/// As [`nearest_distances_with`].
pub fn nearest_distances_masked(
    pred: &Tensor,
    gt: &Tensor,
    pred_len: Option<&[i64]>,
    gt_len: Option<&[i64]>,
) -> Result<(Tensor, Tensor)> {
    let opts = DistanceOptions {
        pred_len,
        gt_len,
        ..DistanceOptions::default()
    };
    nearest_distances_with(pred, gt, &opts)
}

/// Mean of `d [B, N]` over the first `len[b]` entries of each row (all `N` when `None`);
/// padded entries must be 0, as [`nearest_distances_masked`] returns them.
///
/// # Shapes
/// `d [B, N]`, `len [B]` → `[B]`.
///
/// # Errors
/// [`Error::Shape`] when `d` is not 2-D, [`Error::InvalidArgument`] for bad lengths,
/// [`Error::Torch`].
pub fn masked_mean(d: &Tensor, len: Option<&[i64]>) -> Result<Tensor> {
    let size = d.size();
    if size.len() != 2 {
        return Err(Error::Shape {
            name: "d",
            expected: "[B, N]".into(),
            got: format!("{size:?}"),
        });
    }
    match lengths(len, size[0], size[1], "len")? {
        None => Ok(d.f_mean_dim(1, false, None::<Kind>)?),
        Some(l) => {
            let count = Tensor::f_from_slice(&l)?
                .f_to_device(d.device())?
                .f_to_kind(d.kind())?;
            Ok(d.f_sum_dim_intlist([1i64].as_slice(), false, None::<Kind>)?
                .f_div(&count)?)
        }
    }
}

/// The paper's Chamfer loss (Eq. 16): mean d(a→B) + mean d(b→A), per batch element,
/// unsquared distances. Equals 2 × CD-L1.
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]` → `[B]`.
///
/// # Errors
/// As [`nearest_distances`].
pub fn chamfer_loss(pred: &Tensor, gt: &Tensor) -> Result<Tensor> {
    let (d_ab, d_ba) = nearest_distances(pred, gt)?;
    Ok(d_ab.f_mean_dim(1, false, None::<Kind>)? + d_ba.f_mean_dim(1, false, None::<Kind>)?)
}

/// CD-L1 per batch element: ½ (mean d(a→B) + mean d(b→A)).
///
/// # Shapes
/// `[B, N, 3]`, `[B, M, 3]` → `[B]`.
///
/// # Errors
/// As [`nearest_distances`].
pub fn cd_l1(pred: &Tensor, gt: &Tensor) -> Result<Tensor> {
    Ok(chamfer_loss(pred, gt)? * 0.5)
}

/// CD-L2 per batch element: mean d(a→B)² + mean d(b→A)² (no ½), in squared units.
///
/// # Shapes
/// `[B, N, 3]`, `[B, M, 3]` → `[B]`.
///
/// # Errors
/// As [`nearest_distances`].
pub fn cd_l2(pred: &Tensor, gt: &Tensor) -> Result<Tensor> {
    let opts = DistanceOptions {
        squared: true,
        ..DistanceOptions::default()
    };
    let (d_ab, d_ba) = nearest_distances_with(pred, gt, &opts)?;
    Ok(d_ab.f_mean_dim(1, false, None::<Kind>)? + d_ba.f_mean_dim(1, false, None::<Kind>)?)
}

/// The paper's training loss (Eq. 17): `CD(P_c, P_gt) + α · CD(P_f, P_gt)`, averaged over the
/// batch, with CD the Eq. 16 loss [`chamfer_loss`]. For schedules of α, the L2 form and `f32`
/// promotion of half-precision inputs, see [`crate::train::loss::completion_loss`].
///
/// # Shapes
/// `coarse [B, Nc, 3]`, `fine [B, Nf, 3]`, `gt [B, M, 3]` → scalar.
///
/// # Errors
/// As [`nearest_distances`].
pub fn completion_loss(coarse: &Tensor, fine: &Tensor, gt: &Tensor, alpha: f64) -> Result<Tensor> {
    let c = chamfer_loss(coarse, gt)?.f_mean(None::<Kind>)?;
    let f = chamfer_loss(fine, gt)?.f_mean(None::<Kind>)?;
    Ok(c + f * alpha)
}

#[cfg(test)]
mod tests;
