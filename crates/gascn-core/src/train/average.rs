//! An exponential moving average of the weights (Polyak averaging), the weights a run
//! validates and keeps as its best when `TrainConfig::ema` is set.
//!
//! Why: at the learning rates that still make progress, the validation error of the
//! `cpu` preset swings by ±1 ×1e-3 CD-L1 from one epoch to the next (session 5: 31.8–33.2
//! over 7 epochs) while the training weights wander around a minimum. The average of weights
//! from the same run sits nearer its centre: averaging the shipped weights with three later
//! checkpoints of the same lineage gave 30.69 on all 303 validation objects against 31.11 for
//! the best single one (MODEL_CARD, "What each part of the recipe gave").
//!
//! The shadow `s` of each weight `w` follows `s ← d·s + (1 − d)·w` after every optimiser
//! step, with `d = min(decay, (1 + t) / (10 + t))` at step `t` (TensorFlow's
//! `ExponentialMovingAverage` with `num_updates`), so a run from random weights forgets
//! them after a few dozen steps instead of dragging them along for `1 / (1 − decay)` steps.

use tch::Tensor;

use crate::error::{Error, Result};

/// The shadow weights, one per trainable variable, in the trainer's variable order.
#[derive(Debug)]
pub struct WeightAverage {
    decay: f64,
    shadow: Vec<Tensor>,
}

impl WeightAverage {
    /// Starts the average at copies of `params` (fp32, detached).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] unless `decay` is in `[0, 1)`; [`Error::Torch`].
    pub fn new(params: &[Tensor], decay: f64) -> Result<WeightAverage> {
        check_decay(decay)?;
        let shadow = params
            .iter()
            .map(|p| Ok(p.f_detach_copy()?))
            .collect::<Result<Vec<_>>>()?;
        Ok(WeightAverage { decay, shadow })
    }

    /// An average restored from stored tensors (a resumed run); they must match `params`
    /// in number and shapes.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a bad `decay` or a mismatch.
    pub fn from_stored(
        params: &[Tensor],
        shadow: Vec<Tensor>,
        decay: f64,
    ) -> Result<WeightAverage> {
        check_decay(decay)?;
        if shadow.len() != params.len()
            || shadow.iter().zip(params).any(|(s, p)| s.size() != p.size())
        {
            return Err(Error::invalid(
                "ema",
                "the stored averaged weights do not match the network's variables",
            ));
        }
        Ok(WeightAverage { decay, shadow })
    }

    /// The configured decay.
    #[must_use]
    pub fn decay(&self) -> f64 {
        self.decay
    }

    /// The decay used after step `step` (1-based): `min(decay, (1 + step) / (10 + step))`.
    #[must_use]
    pub fn decay_at(&self, step: u64) -> f64 {
        let t = step as f64;
        self.decay.min((1.0 + t) / (10.0 + t))
    }

    /// The shadow tensors, in the trainer's variable order.
    pub fn shadow(&self) -> &[Tensor] {
        &self.shadow
    }

    /// Folds the weights after optimiser step `step` into the average.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `params` does not match; [`Error::Torch`].
    pub fn update<'a>(
        &mut self,
        params: impl IntoIterator<Item = &'a Tensor>,
        step: u64,
    ) -> Result<()> {
        let weight = 1.0 - self.decay_at(step);
        tch::no_grad(|| -> Result<()> {
            let mut n = 0;
            for (s, p) in self.shadow.iter_mut().zip(params) {
                // s + weight·(p − s) = d·s + (1 − d)·p
                let _ = s.f_lerp_(p, weight)?;
                n += 1;
            }
            if n != self.shadow.len() {
                return Err(Error::invalid(
                    "ema",
                    "fewer variables than averaged weights",
                ));
            }
            Ok(())
        })
    }

    /// Exchanges the contents of `params` and the shadow in place: called once the network
    /// computes with the averaged weights, called again the training weights are back,
    /// bit for bit (plain copies).
    ///
    /// # Errors
    /// [`Error::Torch`].
    pub fn swap<'a>(&mut self, params: impl IntoIterator<Item = &'a mut Tensor>) -> Result<()> {
        tch::no_grad(|| -> Result<()> {
            for (s, p) in self.shadow.iter_mut().zip(params) {
                let held = p.f_detach_copy()?;
                p.f_copy_(s)?;
                s.f_copy_(&held)?;
            }
            Ok(())
        })
    }
}

/// `decay` in `[0, 1)`, or [`Error::InvalidArgument`] saying why (also `TrainConfig::validate`).
pub(crate) fn check_decay(decay: f64) -> Result<()> {
    if (0.0..1.0).contains(&decay) {
        Ok(())
    } else {
        Err(Error::invalid(
            "ema",
            format!("decay {decay} is not in [0, 1) (0.999 averages over ~1,000 steps)"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn values(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&t.reshape([-1])).unwrap()
    }

    #[test]
    fn the_average_follows_the_closed_form() {
        let opts = (Kind::Float, Device::Cpu);
        let mut p = Tensor::from_slice(&[1.0f32, -2.0]).set_requires_grad(true);
        let mut avg = WeightAverage::new(&[p.shallow_clone()], 0.9).unwrap();
        let mut expected = [1.0f64, -2.0];
        for step in 1..=40u64 {
            tch::no_grad(|| {
                let _ = p.f_add_(&Tensor::ones([2], opts)).unwrap();
            });
            avg.update([&p], step).unwrap();
            let d = 0.9f64.min((1.0 + step as f64) / (10.0 + step as f64));
            let now = values(&p);
            for (e, w) in expected.iter_mut().zip(&now) {
                *e = d * *e + (1.0 - d) * f64::from(*w);
            }
            for (got, want) in values(&avg.shadow()[0]).iter().zip(&expected) {
                assert!(
                    (f64::from(*got) - want).abs() < 1e-4,
                    "step {step}: {got} vs {want}"
                );
            }
        }
        // Early steps forget the start quickly, later ones use the configured decay.
        assert!((avg.decay_at(1) - 2.0 / 11.0).abs() < 1e-12);
        assert!((avg.decay_at(1_000_000) - 0.9).abs() < 1e-12);
        // The average lags the weights, which rose by 1 per step.
        assert!(values(&avg.shadow()[0])[0] < values(&p)[0]);
        // The training weights keep their gradient flag through updates and swaps.
        assert!(p.requires_grad());
        let before = values(&p);
        let shadow = values(&avg.shadow()[0]);
        avg.swap([&mut p]).unwrap();
        assert_eq!(values(&p), shadow);
        avg.swap([&mut p]).unwrap();
        assert_eq!(values(&p), before);
        assert!(p.requires_grad());
    }

    #[test]
    fn bad_decays_and_mismatched_shadows_are_refused() {
        let p = Tensor::zeros([3], (Kind::Float, Device::Cpu));
        for d in [1.0, -0.1, f64::NAN, 2.0] {
            let err = WeightAverage::new(&[p.shallow_clone()], d).unwrap_err();
            assert!(err.to_string().contains("decay"), "{err}");
        }
        let wrong = vec![Tensor::zeros([4], (Kind::Float, Device::Cpu))];
        assert!(WeightAverage::from_stored(&[p.shallow_clone()], wrong, 0.99).is_err());
        assert!(WeightAverage::from_stored(&[p.shallow_clone()], vec![], 0.99).is_err());
    }
}
