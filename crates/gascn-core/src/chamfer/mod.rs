//! Exact Chamfer distance and F-score, as completion benchmarks (PCN, PoinTr, GRNet) report them.
//!
//! With `a` the prediction, `b` the ground truth, `d(a→B)` = Euclidean distance from a point
//! of `a` to its nearest point of `b` (and `d(b→A)` the reverse):
//!
//! - **CD-L1** = ½ · (mean_a d(a→B) + mean_b d(b→A)) — unsquared distances, halved
//!   (PoinTr's `ChamferDistanceL1`).
//! - **CD-L2** = mean_a d(a→B)² + mean_b d(b→A)² — squared distances, summed, **no ½**
//!   (PoinTr's `ChamferDistanceL2`; the GASCN paper's Table 1 quotes it ×10³, most papers ×10⁴).
//! - **F-score@τ** = 2PR / (P + R), precision P = fraction of predicted points with
//!   d(a→B) < τ, recall R = fraction of ground-truth points with d(b→A) < τ; τ is an
//!   unsquared distance in the clouds' units, default [`DEFAULT_TAU`] = 0.01. F = 0 when
//!   P + R = 0.
//!
//! Nearest neighbours are exact (cell-grid or kd-tree search in `f32`, distances re-evaluated in `f64`) and
//! every sum accumulates in `f64`. The API returns raw values; human-facing output (the CLI)
//! scales CD-L1 by 10³ and CD-L2 by 10⁴, the convention of the completion literature.
//!
//! [`tensor`] holds the differentiable Chamfer loss (the paper's Eq. 16–17) for training.

pub mod tensor;

use crate::cloud::{validate, Point3};
use crate::error::Result;
use crate::knn::{nearest_unchecked, Nearest};
use rayon::prelude::*;

/// Default F-score threshold τ (unsquared distance, the clouds' units).
pub const DEFAULT_TAU: f64 = 0.01;

/// Scale of CD-L1 in human-facing output (the literature's "CD-L1 ×10³").
pub const CD_L1_DISPLAY_SCALE: f64 = 1e3;
/// Scale of CD-L2 in human-facing output (the literature's "CD-L2 ×10⁴").
pub const CD_L2_DISPLAY_SCALE: f64 = 1e4;

/// The scalar metrics of one (prediction, ground truth) pair. Raw, unscaled values.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// ½ (mean d(a→B) + mean d(b→A)), in the clouds' units.
    pub cd_l1: f64,
    /// mean d(a→B)² + mean d(b→A)², in the clouds' units squared.
    pub cd_l2: f64,
    /// Harmonic mean of precision and recall at `tau`.
    pub f_score: f64,
    /// Fraction of predicted points within `tau` (strictly closer) of the ground truth.
    pub precision: f64,
    /// Fraction of ground-truth points within `tau` (strictly closer) of the prediction.
    pub recall: f64,
    /// The threshold used.
    pub tau: f64,
    /// Number of predicted points.
    pub n_pred: usize,
    /// Number of ground-truth points.
    pub n_gt: usize,
}

impl Metrics {
    /// The metrics from per-point nearest distances both ways (`d_ab`: prediction → ground
    /// truth, `d_ba`: the reverse), Euclidean and unsquared. Both must be non-empty.
    #[must_use]
    pub fn from_distances(d_ab: &[f64], d_ba: &[f64], tau: f64) -> Self {
        let mean = |d: &[f64]| d.iter().sum::<f64>() / d.len() as f64;
        let mean_sq = |d: &[f64]| d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64;
        let frac_within =
            |d: &[f64]| d.iter().filter(|&&x| x < tau).count() as f64 / d.len() as f64;
        let (precision, recall) = (frac_within(d_ab), frac_within(d_ba));
        let f_score = if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        Metrics {
            cd_l1: 0.5 * (mean(d_ab) + mean(d_ba)),
            cd_l2: mean_sq(d_ab) + mean_sq(d_ba),
            f_score,
            precision,
            recall,
            tau,
            n_pred: d_ab.len(),
            n_gt: d_ba.len(),
        }
    }
}

/// Metrics plus the per-point nearest neighbours both ways (for heat maps of the paper's
/// per-point distance study, §5.1).
#[derive(Debug, Clone, PartialEq)]
pub struct ChamferReport {
    /// The scalar metrics.
    pub metrics: Metrics,
    /// For each predicted point, its nearest ground-truth point and the distance.
    pub pred_to_gt: Nearest,
    /// For each ground-truth point, its nearest predicted point and the distance.
    pub gt_to_pred: Nearest,
}

fn check_tau(tau: f64) -> Result<()> {
    if tau.is_finite() && tau > 0.0 {
        Ok(())
    } else {
        Err(crate::Error::invalid(
            "tau",
            format!("{tau}: must be a positive finite distance"),
        ))
    }
}

/// Exact nearest neighbours both ways and the metrics, for `pred` against `gt`.
///
/// Both directions are built and queried in parallel.
///
/// # Errors
/// Empty or non-finite clouds; `tau` not positive and finite.
///
/// # Example
/// ```
/// use gascn_core::chamfer::chamfer;
/// let gt = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
/// let pred = [[0.0, 0.003, 0.0], [1.0, 0.0, 0.02]];
/// let r = chamfer(&pred, &gt, 0.01)?;
/// // each direction: distances 0.003 and 0.02
/// assert!((r.metrics.cd_l1 - 0.0115).abs() < 1e-9);
/// assert!((r.metrics.cd_l2 - 2.0 * (0.003f64.powi(2) + 0.02f64.powi(2)) / 2.0).abs() < 1e-7);
/// assert!((r.metrics.f_score - 0.5).abs() < 1e-12);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn chamfer(pred: &[Point3], gt: &[Point3], tau: f64) -> Result<ChamferReport> {
    validate(pred, "prediction")?;
    validate(gt, "ground truth")?;
    check_tau(tau)?;
    Ok(chamfer_unchecked(pred, gt, tau))
}

fn chamfer_unchecked(pred: &[Point3], gt: &[Point3], tau: f64) -> ChamferReport {
    let (pred_to_gt, gt_to_pred) = rayon::join(
        || nearest_unchecked(pred, gt),
        || nearest_unchecked(gt, pred),
    );
    let metrics = Metrics::from_distances(&pred_to_gt.distances, &gt_to_pred.distances, tau);
    ChamferReport {
        metrics,
        pred_to_gt,
        gt_to_pred,
    }
}

/// The scalar metrics only (same numbers as [`chamfer`]).
///
/// # Errors
/// As [`chamfer`].
pub fn metrics(pred: &[Point3], gt: &[Point3], tau: f64) -> Result<Metrics> {
    chamfer(pred, gt, tau).map(|r| r.metrics)
}

/// [`metrics`] for a batch of (prediction, ground truth) pairs, parallel over pairs and points.
///
/// # Errors
/// As [`chamfer`], for the first failing pair; the message names its position.
pub fn metrics_batch(pairs: &[(&[Point3], &[Point3])], tau: f64) -> Result<Vec<Metrics>> {
    check_tau(tau)?;
    for (i, (p, g)) in pairs.iter().enumerate() {
        validate(p, &format!("prediction {i} of the batch"))?;
        validate(g, &format!("ground truth {i} of the batch"))?;
    }
    Ok(pairs
        .par_iter()
        .map(|(p, g)| chamfer_unchecked(p, g, tau).metrics)
        .collect())
}

/// Brute-force O(N·M) reference of [`chamfer`], for tests.
#[must_use]
pub fn chamfer_brute_force(pred: &[Point3], gt: &[Point3], tau: f64) -> ChamferReport {
    let pred_to_gt = crate::knn::brute::nearest(pred, gt);
    let gt_to_pred = crate::knn::brute::nearest(gt, pred);
    let metrics = Metrics::from_distances(&pred_to_gt.distances, &gt_to_pred.distances, tau);
    ChamferReport {
        metrics,
        pred_to_gt,
        gt_to_pred,
    }
}

#[cfg(test)]
mod tests;
