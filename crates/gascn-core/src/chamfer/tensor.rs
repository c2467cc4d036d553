//! Differentiable Chamfer distances on libtorch tensors: the training loss of the paper's
//! Eq. 12–13, and batched GPU metrics with the same definitions as the CPU path.
//!
//! Nearest neighbours are found without gradient on the tensors' device
//! ([`crate::knn::tensor::nearest`]); the matched points are then gathered and the distances
//! recomputed with autograd, so gradients flow to both clouds (a subgradient where matches
//! change, as in every Chamfer implementation).

use crate::error::Result;
use crate::knn::tensor::{check_bn3, nearest};
use tch::{Kind, Tensor};

/// Per-point distances both ways, with gradient.
///
/// # Shapes
/// `pred [B, N, 3]`, `gt [B, M, 3]` → `(d_pred_to_gt [B, N], d_gt_to_pred [B, M])`,
/// Euclidean, unsquared.
///
/// # Errors
/// [`crate::Error::Shape`] for wrong shapes or mismatched batch sizes, [`crate::Error::Torch`].
pub fn nearest_distances(pred: &Tensor, gt: &Tensor) -> Result<(Tensor, Tensor)> {
    check_bn3(pred, "pred")?;
    check_bn3(gt, "gt")?;
    let d_ab = matched_distance(pred, gt)?;
    let d_ba = matched_distance(gt, pred)?;
    Ok((d_ab, d_ba))
}

/// `|q_i − t_{nn(i)}|` for every query point, differentiable in both `q` and `t`.
fn matched_distance(q: &Tensor, t: &Tensor) -> Result<Tensor> {
    let (idx, _) = nearest(q, t)?; // [B, N]
    let gather_idx = idx.f_unsqueeze(-1)?.f_expand([-1, -1, 3], false)?;
    let matched = t.f_gather(1, &gather_idx, false)?; // [B, N, 3]
                                                      // The norm's backward is defined as 0 at a zero difference (exact matches), not NaN.
    Ok((q - matched).f_norm_scalaropt_dim(2.0, [-1i64].as_slice(), false)?)
}

/// The paper's Chamfer loss (Eq. 12): mean d(a→B) + mean d(b→A), per batch element.
/// Equals 2 × CD-L1.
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

/// CD-L2 per batch element: mean d(a→B)² + mean d(b→A)² (no ½).
///
/// # Shapes
/// `[B, N, 3]`, `[B, M, 3]` → `[B]`.
///
/// # Errors
/// As [`nearest_distances`].
pub fn cd_l2(pred: &Tensor, gt: &Tensor) -> Result<Tensor> {
    let (d_ab, d_ba) = nearest_distances(pred, gt)?;
    Ok(d_ab.f_square()?.f_mean_dim(1, false, None::<Kind>)?
        + d_ba.f_square()?.f_mean_dim(1, false, None::<Kind>)?)
}

/// The paper's training loss (Eq. 13): `CD(P_c, P_gt) + α · CD(P_f, P_gt)`, averaged over the
/// batch, with CD the Eq. 12 loss [`chamfer_loss`].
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
