//! Adam (Kingma & Ba 2015) over a list of tensors, with its moments held by the caller: the
//! trainer saves them for an exact resume (tch's optimiser keeps them private), and the
//! benchmarks time the very same update.

use crate::error::{Error, Result};
use tch::{Kind, Tensor};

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
/// this update (≥ 1, for the bias corrections), `lr` the learning rate. Parameters, gradients
/// and moments are fp32 (the trainer's master weights).
///
/// libtorch's fused CPU kernel (`_fused_adam_`, through `crate::shim`): one pass over each
/// parameter, its gradient and both moments. Written as tensor ops, the same update took ~14
/// passes and as many temporaries (18–25 ms of a `cpu`-preset step for its 5.1M parameters,
/// against ~3–4 ms fused). It computes `√v / √(1 − β₂ᵗ) + ε` where the op sequence computed
/// `√(v / (1 − β₂ᵗ)) + ε`: the same update up to rounding (the test below holds it to the op
/// sequence).
///
/// # Errors
/// [`crate::Error::InvalidArgument`] when a parameter, its gradient and its moments differ in
/// shape, are not fp32 or not contiguous (the kernel walks the four buffers side by side and
/// checks none of this itself); [`crate::Error::Torch`] from libtorch.
pub fn adam_step<'a>(
    params: impl IntoIterator<Item = &'a mut Tensor>,
    moments: &mut [(Tensor, Tensor)],
    lr: f64,
    cfg: &AdamConfig,
    step: u64,
) -> Result<()> {
    let (mut p, mut g, mut m, mut v) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (param, (m1, m2)) in params.into_iter().zip(moments.iter()) {
        let grad = param.grad();
        if !grad.defined() {
            continue;
        }
        let shape = param.size();
        for (what, t) in [
            ("gradient", &grad),
            ("first moment", m1),
            ("second moment", m2),
        ] {
            if t.size() != shape {
                return Err(Error::invalid(
                    "adam moments",
                    format!(
                        "a parameter of shape {shape:?} has a {what} of shape {:?}",
                        t.size()
                    ),
                ));
            }
        }
        for t in [&*param, &grad, m1, m2] {
            if t.kind() != Kind::Float || !t.is_contiguous() {
                return Err(Error::invalid(
                    "adam parameters",
                    format!(
                        "the fused update wants contiguous fp32 tensors, got {:?} (contiguous: {})",
                        t.kind(),
                        t.is_contiguous()
                    ),
                ));
            }
        }
        p.push(&*param);
        g.push(grad);
        m.push(m1);
        v.push(m2);
    }
    tch::no_grad(|| {
        crate::shim::fused_adam(&p, &g, &m, &v, step, lr, cfg.beta1, cfg.beta2, cfg.eps)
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

    /// Adam written as tensor ops, the reference the fused kernel is held to.
    fn reference_step(
        p: &mut Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        lr: f64,
        cfg: &AdamConfig,
        step: i32,
    ) {
        let (b1, b2) = (cfg.beta1, cfg.beta2);
        let (bc1, bc2) = (1.0 - b1.powi(step), 1.0 - b2.powi(step));
        tch::no_grad(|| {
            *m = &*m * b1 + g * (1.0 - b1);
            *v = &*v * b2 + g * g * (1.0 - b2);
            let denom = (&*v / bc2).sqrt() + cfg.eps;
            let _ = p.f_sub_(&(&*m / denom * (lr / bc1))).unwrap();
        });
    }

    /// Twenty updates of three parameters of different shapes (one without a gradient, which
    /// must not move) against the op sequence, to rounding.
    #[test]
    fn fused_update_matches_the_op_sequence() {
        use crate::model::init::test_tensor;
        let cfg = AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        let shapes: [&[i64]; 3] = [&[7, 5], &[300], &[2, 3, 4]];
        let mut params: Vec<Tensor> = shapes
            .iter()
            .enumerate()
            .map(|(i, s)| {
                test_tensor(s, i as u64, true)
                    .to_kind(Kind::Float)
                    .set_requires_grad(true)
            })
            .collect();
        let mut reference: Vec<Tensor> = params.iter().map(|p| p.detach().copy()).collect();
        let initial: Vec<Tensor> = params.iter().map(|p| p.detach().copy()).collect();
        let mut moments = zero_moments(&params).unwrap();
        let mut ref_moments = zero_moments(&reference).unwrap();
        for step in 1..=20u64 {
            let grads: Vec<Tensor> = shapes
                .iter()
                .enumerate()
                .map(|(i, s)| test_tensor(s, 100 * step + i as u64, true).to_kind(Kind::Float))
                .collect();
            for (i, p) in params.iter_mut().enumerate() {
                p.zero_grad();
                if i != 1 {
                    (&*p * &grads[i]).sum(Kind::Float).backward();
                }
            }
            adam_step(params.iter_mut(), &mut moments, 1e-2, &cfg, step).unwrap();
            for i in [0, 2] {
                let (m, v) = &mut ref_moments[i];
                reference_step(&mut reference[i], &grads[i], m, v, 1e-2, &cfg, step as i32);
            }
        }
        for i in [0, 2] {
            let diff = (&params[i] - &reference[i]).abs().max().double_value(&[]);
            assert!(diff < 1e-5, "parameter {i}: {diff}");
            assert!(!params[i].equal(&initial[i]), "parameter {i} did not move");
        }
        // No gradient, no update.
        assert!(params[1].equal(&reference[1]));
    }

    /// Moments of the wrong shape are refused before the kernel, which would walk past their
    /// end.
    #[test]
    fn mismatched_moments_are_an_error() {
        let cfg = AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        let mut x = [Tensor::zeros([4], (Kind::Float, Device::Cpu)).set_requires_grad(true)];
        (&x[0] * 2.0).sum(Kind::Float).backward();
        let mut m = vec![(
            Tensor::zeros([3], (Kind::Float, Device::Cpu)),
            Tensor::zeros([3], (Kind::Float, Device::Cpu)),
        )];
        assert!(adam_step(x.iter_mut(), &mut m, 0.1, &cfg, 1).is_err());
    }
}
