//! Adam (Kingma & Ba 2015) over a list of tensors, with its moments held by the caller: the
//! trainer saves them for an exact resume (tch's optimiser keeps them private), and the
//! benchmarks time the very same update.

use crate::error::Result;
use tch::Tensor;

/// Adam's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Decay of the first moment.
    pub beta1: f64,
    /// Decay of the second moment.
    pub beta2: f64,
    /// Added to `√v̂` in the denominator.
    pub eps: f64,
}

/// Zeroed first and second moments, one pair per parameter (same shapes).
///
/// # Errors
/// [`crate::Error::Torch`] from libtorch.
pub fn zero_moments(params: &[Tensor]) -> Result<Vec<(Tensor, Tensor)>> {
    params
        .iter()
        .map(|p| Ok((p.f_zeros_like()?, p.f_zeros_like()?)))
        .collect()
}

/// One Adam update of every parameter that has a gradient, in place: `step` is the number of
/// this update (≥ 1, for the bias corrections), `lr` the learning rate.
///
/// # Errors
/// [`crate::Error::Torch`] from libtorch.
pub fn adam_step<'a>(
    params: impl IntoIterator<Item = &'a mut Tensor>,
    moments: &mut [(Tensor, Tensor)],
    lr: f64,
    cfg: &AdamConfig,
    step: u64,
) -> Result<()> {
    let AdamConfig {
        beta1: b1,
        beta2: b2,
        eps,
    } = *cfg;
    let t = i32::try_from(step).unwrap_or(i32::MAX);
    let bc1 = 1.0 - b1.powi(t);
    let bc2 = 1.0 - b2.powi(t);
    tch::no_grad(|| -> Result<()> {
        for (p, (m, v)) in params.into_iter().zip(moments.iter_mut()) {
            let g = p.grad();
            if !g.defined() {
                continue;
            }
            let _ = m.f_mul_scalar_(b1)?;
            let _ = m.f_add_(&g.f_mul_scalar(1.0 - b1)?)?;
            let _ = v.f_mul_scalar_(b2)?;
            let _ = v.f_add_(&g.f_mul(&g)?.f_mul_scalar(1.0 - b2)?)?;
            let denom = v.f_div_scalar(bc2)?.f_sqrt()?.f_add_scalar(eps)?;
            let update = m.f_div(&denom)?.f_mul_scalar(lr / bc1)?;
            let _ = p.f_sub_(&update)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    /// Minimises (x − 3)² from 0: the first step moves by lr exactly (bias-corrected Adam),
    /// and a few hundred steps reach the minimum.
    #[test]
    fn first_step_is_lr_and_it_converges() {
        let mut x = vec![Tensor::zeros([1], (Kind::Float, Device::Cpu)).set_requires_grad(true)];
        let mut m = zero_moments(&x).unwrap();
        let cfg = AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        for step in 1..=500 {
            x[0].zero_grad();
            (&x[0] - 3.0).square().sum(Kind::Float).backward();
            adam_step(x.iter_mut(), &mut m, 0.05, &cfg, step).unwrap();
            if step == 1 {
                assert!((x[0].double_value(&[0]) - 0.05).abs() < 1e-6);
            }
        }
        assert!((x[0].double_value(&[0]) - 3.0).abs() < 1e-2);
    }
}
