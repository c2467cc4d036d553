//! The training objective of §3.3: `L = CD(P_c, P_gt) + α · CD(P_f, P_gt)` (Eq. 17), with
//! `P_c` the coarse and `P_f` the fine (densified) output, and CD either the paper's Eq. 16
//! ([`LossForm::L1`]) or PCN's squared form ([`LossForm::L2`]).
//!
//! Distances come from [`crate::chamfer::tensor`]: exact nearest neighbours (kd-tree on the
//! CPU, chunked brute force on CUDA) and autograd through the matched distances.
//!
//! # Example
//! ```
//! use gascn_core::train::{completion_loss, LossConfig};
//! use tch::{Kind, Tensor};
//! let gt = Tensor::rand([2, 64, 3], (Kind::Float, tch::Device::Cpu));
//! let coarse = Tensor::rand([2, 16, 3], (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
//! let fine = Tensor::rand([2, 64, 3], (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
//! let parts = completion_loss(&coarse, &fine, &gt, &LossConfig::default(), 0)?;
//! assert_eq!(parts.alpha, 0.01);
//! parts.total.backward();
//! # Ok::<(), gascn_core::Error>(())
//! ```

use crate::chamfer::tensor::{nearest_distances_with, DistanceOptions, NeighbourSearch};
use crate::error::{Error, Result};
use tch::{Kind, Tensor};

/// Which Chamfer distance the loss uses, with `d(a→B)` the Euclidean distance from a point of
/// `a` to its nearest point of `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossForm {
    /// The paper's Eq. 16: `mean_a d(a→B) + mean_b d(b→A)`, unsquared distances (= 2 × the
    /// CD-L1 metric), in the clouds' units. The default.
    #[default]
    L1,
    /// PCN's CD-L2: `mean_a d(a→B)² + mean_b d(b→A)²` (= the CD-L2 metric), squared units.
    L2,
}

/// The weight α of the fine-output term as a function of the optimiser step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AlphaSchedule {
    /// α fixed for the whole run.
    Constant(f64),
    /// Piecewise constant: `values[i]` from step `at_steps[i]` until the next boundary.
    /// `at_steps` starts at 0 and strictly increases; both lists have the same length.
    Steps {
        /// α of each phase.
        values: Vec<f64>,
        /// First step of each phase.
        at_steps: Vec<u64>,
    },
    /// Linear ramp from `from` at step 0 to `to` at step `over_steps`, then constant `to`.
    Linear {
        /// α at step 0.
        from: f64,
        /// α from step `over_steps` on.
        to: f64,
        /// Length of the ramp in steps (0: `to` from the start).
        over_steps: u64,
    },
}

impl Default for AlphaSchedule {
    /// PCN's schedule: α = 0.01, 0.1, 0.5, 1.0 from steps 0, 10 000, 20 000, 50 000.
    fn default() -> Self {
        AlphaSchedule::Steps {
            values: vec![0.01, 0.1, 0.5, 1.0],
            at_steps: vec![0, 10_000, 20_000, 50_000],
        }
    }
}

impl AlphaSchedule {
    /// α at optimiser step `step` (0-based).
    ///
    /// For a schedule that fails [`AlphaSchedule::validate`]: an empty `Steps` gives NaN, a
    /// first boundary after 0 gives `values[0]` before it; nothing panics.
    #[must_use]
    pub fn alpha_at(&self, step: u64) -> f64 {
        match self {
            AlphaSchedule::Constant(a) => *a,
            AlphaSchedule::Steps { values, at_steps } => {
                let phase = at_steps.partition_point(|&s| s <= step).saturating_sub(1);
                values
                    .get(phase.min(values.len().saturating_sub(1)))
                    .copied()
                    .unwrap_or(f64::NAN)
            }
            AlphaSchedule::Linear {
                from,
                to,
                over_steps,
            } => {
                if step >= *over_steps {
                    *to
                } else {
                    from + (to - from) * (step as f64 / *over_steps as f64)
                }
            }
        }
    }

    /// Checks the schedule: finite, non-negative values; `Steps` lists of equal, non-zero
    /// length, `at_steps` starting at 0 and strictly increasing.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] naming `alpha` and the problem.
    pub fn validate(&self) -> Result<()> {
        let ok = |a: f64| a.is_finite() && a >= 0.0;
        match self {
            AlphaSchedule::Constant(a) if !ok(*a) => Err(Error::invalid(
                "alpha",
                format!("α = {a} is not finite and ≥ 0"),
            )),
            AlphaSchedule::Linear { from, to, .. } if !ok(*from) || !ok(*to) => Err(
                Error::invalid("alpha", format!("ramp {from} → {to} is not finite and ≥ 0")),
            ),
            AlphaSchedule::Steps { values, at_steps } => {
                if values.is_empty() || values.len() != at_steps.len() {
                    return Err(Error::invalid(
                        "alpha",
                        format!(
                            "{} values for {} step boundaries (need the same, at least one)",
                            values.len(),
                            at_steps.len()
                        ),
                    ));
                }
                if at_steps[0] != 0 || at_steps.windows(2).any(|w| w[0] >= w[1]) {
                    return Err(Error::invalid(
                        "alpha",
                        format!("step boundaries {at_steps:?} must start at 0 and increase"),
                    ));
                }
                if let Some(a) = values.iter().find(|&&a| !ok(a)) {
                    return Err(Error::invalid(
                        "alpha",
                        format!("α = {a} is not finite and ≥ 0"),
                    ));
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

impl std::str::FromStr for AlphaSchedule {
    type Err = Error;

    /// Parses the command-line spelling of a schedule:
    ///
    /// - `0.5` — constant α;
    /// - `pcn` — PCN's steps ([`AlphaSchedule::default`]);
    /// - `pcn:TOTAL` — PCN's milestones scaled to a run of `TOTAL` steps (PCN's 10k/20k/50k of
    ///   its 300k steps become 3.3 %, 6.7 % and 16.7 % of `TOTAL`), so a short run reaches
    ///   α = 1 instead of training the fine output at 1 % weight throughout;
    /// - `ramp:FROM:TO:STEPS` — linear from `FROM` to `TO` over `STEPS` steps, then `TO`;
    /// - `steps:A@S,B@S,…` — piecewise constant, `A` from step `S` on (first `S` = 0).
    ///
    /// ```
    /// use gascn_core::train::AlphaSchedule;
    /// let s: AlphaSchedule = "ramp:0.1:1:1000".parse()?;
    /// assert!((s.alpha_at(500) - 0.55).abs() < 1e-12);
    /// assert_eq!("pcn:3000".parse::<AlphaSchedule>()?.alpha_at(3000), 1.0);
    /// # Ok::<(), gascn_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] naming `alpha` for a spelling not listed above or a
    /// schedule that fails [`AlphaSchedule::validate`].
    fn from_str(spec: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::invalid(
                "alpha",
                format!(
                    "{spec:?}: {why} (expected a number, pcn, pcn:TOTAL_STEPS, \
                     ramp:FROM:TO:STEPS or steps:A@STEP,B@STEP,…)"
                ),
            )
        };
        let num = |s: &str| s.trim().parse::<f64>().map_err(|_| bad("not a number"));
        let int = |s: &str| s.trim().parse::<u64>().map_err(|_| bad("not a step count"));
        let parts: Vec<&str> = spec.trim().split(':').collect();
        let schedule = match parts.as_slice() {
            ["pcn"] => AlphaSchedule::default(),
            ["pcn", total] => {
                let total = int(total)?;
                if total < 30 {
                    return Err(bad("a scaled PCN schedule needs at least 30 steps"));
                }
                // PCN: 300k steps, milestones at 10k, 20k, 50k.
                AlphaSchedule::Steps {
                    values: vec![0.01, 0.1, 0.5, 1.0],
                    at_steps: vec![0, total / 30, total / 15, total / 6],
                }
            }
            ["ramp", from, to, steps] => AlphaSchedule::Linear {
                from: num(from)?,
                to: num(to)?,
                over_steps: int(steps)?,
            },
            ["steps", list] => {
                let mut values = Vec::new();
                let mut at_steps = Vec::new();
                for item in list.split(',') {
                    let (a, s) = item.split_once('@').ok_or_else(|| bad("A@STEP expected"))?;
                    values.push(num(a)?);
                    at_steps.push(int(s)?);
                }
                AlphaSchedule::Steps { values, at_steps }
            }
            [single] => AlphaSchedule::Constant(num(single)?),
            _ => return Err(bad("unknown form")),
        };
        schedule.validate()?;
        Ok(schedule)
    }
}

/// Configuration of the training loss.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LossConfig {
    /// Chamfer form of both terms. Default [`LossForm::L1`] (the paper's Eq. 16).
    #[serde(default)]
    pub form: LossForm,
    /// Weight of the fine term. Default PCN's step schedule ([`AlphaSchedule::default`]).
    #[serde(default)]
    pub alpha: AlphaSchedule,
    /// Nearest-neighbour search. Default [`NeighbourSearch::Auto`] (kd-tree on CPU, device
    /// brute force on CUDA).
    #[serde(default)]
    pub search: NeighbourSearch,
}

impl LossConfig {
    /// α at optimiser step `step`.
    #[must_use]
    pub fn alpha_at(&self, step: u64) -> f64 {
        self.alpha.alpha_at(step)
    }

    /// Checks the configuration ([`AlphaSchedule::validate`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`].
    pub fn validate(&self) -> Result<()> {
        self.alpha.validate()
    }
}

/// The loss of one step and its parts.
#[derive(Debug)]
pub struct LossParts {
    /// `coarse + α · fine`, a 0-dim tensor with gradient to the coarse and fine outputs (and to
    /// `gt` if it requires grad). `f32` for `f16`/`bf16`/`f32` inputs, `f64` for `f64`.
    pub total: Tensor,
    /// Batch mean of the coarse term CD(P_c, P_gt), detached.
    pub coarse: f64,
    /// Batch mean of the fine term CD(P_f, P_gt), detached (unweighted).
    pub fine: f64,
    /// The α used at this step.
    pub alpha: f64,
}

/// Promotes half-precision coordinates to `f32`, so distances and their means are accurate.
fn promote(t: &Tensor) -> Result<Tensor> {
    Ok(match t.kind() {
        Kind::Half | Kind::BFloat16 => t.f_to_kind(Kind::Float)?,
        _ => t.shallow_clone(),
    })
}

/// Chamfer term per batch element, `[B]`, under `config`'s form and search.
fn chamfer(pred: &Tensor, gt: &Tensor, config: &LossConfig) -> Result<Tensor> {
    let opts = DistanceOptions {
        search: config.search,
        squared: config.form == LossForm::L2,
        ..DistanceOptions::default()
    };
    let (d_ab, d_ba) = nearest_distances_with(pred, gt, &opts)?;
    Ok(d_ab.f_mean_dim(1, false, None::<Kind>)? + d_ba.f_mean_dim(1, false, None::<Kind>)?)
}

/// The training loss of Eq. 17 at optimiser step `step`:
/// `mean_b CD(coarse_b, gt_b) + α(step) · mean_b CD(fine_b, gt_b)`, CD per [`LossForm`].
///
/// Half-precision inputs are cast to `f32` before the distances (the cast is differentiable,
/// so gradients reach the `bf16` outputs). Reading [`LossParts::coarse`] and
/// [`LossParts::fine`] synchronises with the device.
///
/// # Shapes
/// `coarse [B, Nc, 3]`, `fine [B, Nf, 3]`, `gt [B, M, 3]`, same device → scalar.
///
/// # Errors
/// [`Error::InvalidArgument`] for an invalid [`LossConfig`]; otherwise as
/// [`crate::chamfer::tensor::nearest_distances_with`] ([`Error::Shape`] for bad shapes,
/// dtypes, batch sizes or devices).
pub fn completion_loss(
    coarse: &Tensor,
    fine: &Tensor,
    gt: &Tensor,
    config: &LossConfig,
    step: u64,
) -> Result<LossParts> {
    config.validate()?;
    let alpha = config.alpha_at(step);
    let (coarse, fine, gt) = (promote(coarse)?, promote(fine)?, promote(gt)?);
    let c = chamfer(&coarse, &gt, config)?.f_mean(None::<Kind>)?;
    let f = chamfer(&fine, &gt, config)?.f_mean(None::<Kind>)?;
    let total = c.f_add(&f.f_mul_scalar(alpha)?)?;
    Ok(LossParts {
        coarse: c.f_double_value(&[])?,
        fine: f.f_double_value(&[])?,
        total,
        alpha,
    })
}

#[cfg(test)]
mod tests;
