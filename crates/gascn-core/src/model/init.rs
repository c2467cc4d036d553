//! Weight initialisation from an explicit seed, never from libtorch's generator.
//!
//! libtorch's default generator is one per process: `tch::manual_seed` followed by layer
//! constructors draws from it, and so does any other thread that draws random numbers at the
//! same time — a second model being built, a test's `Tensor::randn`, a user's own code in a
//! robotics stack. Two runs with the same seed then start from different weights, at random
//! (that is how the trainer's resume test failed once in CI). Here every variable's values come
//! from its own ChaCha8 stream, keyed by the seed and the variable's full name
//! (`decoder.phi1.0.weight`), so the weights depend on nothing else: not on other threads, not
//! on the order in which the modules are built.
//!
//! The distributions are the ones tch's own constructors use: a Linear layer's weight is
//! Kaiming-uniform for LeakyReLU-like activations (bound `√(6 / in)`), its bias uniform with
//! bound `1 / √in` (PyTorch's `nn.Linear`); GAT's parameters are Glorot-uniform.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{nn, Tensor};

/// Where a network's initial weights come from: a seed. `Copy`; pass it to every constructor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WeightInit {
    seed: u64,
}

impl WeightInit {
    /// Weights drawn from `seed`: the same seed gives bit-identical weights, whatever else
    /// the process does at the same time.
    #[must_use]
    pub fn new(seed: u64) -> WeightInit {
        WeightInit { seed }
    }

    /// A trainable f32 variable `name` of shape `dims` under `vs`, uniform in `[−bound, bound)`.
    pub fn uniform(self, vs: &nn::Path, name: &str, dims: &[i64], bound: f64) -> Tensor {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        // One stream per variable: a 64-bit FNV-1a hash of its full name.
        rng.set_stream(fnv1a(vs.path(name).as_bytes()));
        let n: i64 = dims.iter().product();
        let b = bound as f32;
        let values: Vec<f32> = (0..n).map(|_| rng.random_range(-b..b)).collect();
        let t = Tensor::from_slice(&values).reshape(dims);
        vs.var_copy(name, &t)
    }

    /// A Linear layer `in_dim → out_dim` under `vs` (variables `weight [out, in]`,
    /// `bias [out]`), initialised as tch's `nn::linear` with its default config.
    #[must_use]
    pub fn linear(self, vs: &nn::Path, in_dim: i64, out_dim: i64) -> nn::Linear {
        let fan_in = in_dim as f64;
        nn::Linear {
            ws: self.uniform(vs, "weight", &[out_dim, in_dim], (6.0 / fan_in).sqrt()),
            bs: Some(self.uniform(vs, "bias", &[out_dim], 1.0 / fan_in.sqrt())),
        }
    }

    /// A Glorot-uniform variable (bound `√(6 / (fan_in + fan_out))`), as the GAT paper.
    pub fn glorot(
        self,
        vs: &nn::Path,
        name: &str,
        dims: &[i64],
        fan_in: i64,
        fan_out: i64,
    ) -> Tensor {
        let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
        self.uniform(vs, name, dims, bound)
    }
}

impl Default for WeightInit {
    /// Seed 0.
    fn default() -> Self {
        WeightInit::new(0)
    }
}

/// Random test inputs of shape `dims` (f64: uniform in `[0, 1)`, or standard normal), from
/// `seed` alone: tests run on parallel threads, and libtorch's generator is shared by all of
/// them.
#[cfg(test)]
pub(crate) fn test_tensor(dims: &[i64], seed: u64, normal: bool) -> Tensor {
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n: i64 = dims.iter().product();
    let values: Vec<f64> = (0..n)
        .map(|_| {
            if normal {
                StandardNormal.sample(&mut rng)
            } else {
                rng.random::<f64>()
            }
        })
        .collect();
    Tensor::from_slice(&values).reshape(dims)
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use tch::{Device, Kind};

    fn values(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&t.reshape([-1])).unwrap()
    }

    #[test]
    fn same_seed_same_values_different_names_or_seeds_differ() {
        let vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root() / "layer";
        let a = WeightInit::new(7).uniform(&p, "a", &[4, 5], 0.5);
        let vs2 = nn::VarStore::new(Device::Cpu);
        let a2 = WeightInit::new(7).uniform(&(vs2.root() / "layer"), "a", &[4, 5], 0.5);
        let b = WeightInit::new(7).uniform(&p, "b", &[4, 5], 0.5);
        let a8 = WeightInit::new(8).uniform(&(vs2.root() / "other"), "a", &[4, 5], 0.5);
        assert_eq!(a.size(), [4, 5]);
        assert_eq!(a.kind(), Kind::Float);
        assert!(a.requires_grad());
        assert_eq!(values(&a), values(&a2));
        assert_ne!(values(&a), values(&b));
        assert_ne!(values(&a), values(&a8));
        let v = values(&a);
        assert!(v.iter().all(|x| (-0.5..0.5).contains(x)));
        // Not a constant: spread over the range.
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        assert!(mean.abs() < 0.25 && v.iter().any(|&x| x > 0.2) && v.iter().any(|&x| x < -0.2));
    }

    #[test]
    fn linear_bounds_match_tch_defaults() {
        let vs = nn::VarStore::new(Device::Cpu);
        let l = WeightInit::new(1).linear(&(vs.root() / "l"), 96, 300);
        assert_eq!(l.ws.size(), [300, 96]);
        assert_eq!(l.bs.as_ref().unwrap().size(), [300]);
        let w = values(&l.ws);
        let bound = (6.0f32 / 96.0).sqrt();
        let max = w.iter().fold(0f32, |m, x| m.max(x.abs()));
        // 28,800 uniform draws come within 1 % of the bound.
        assert!(max < bound && max > 0.99 * bound, "{max} vs {bound}");
        let names: Vec<String> = vs.variables().into_keys().collect();
        assert!(names.contains(&"l.weight".to_string()) && names.contains(&"l.bias".to_string()));
    }

    #[test]
    fn values_do_not_depend_on_other_threads_drawing_from_libtorch() {
        let build = || {
            let vs = nn::VarStore::new(Device::Cpu);
            values(&WeightInit::new(3).uniform(&vs.root(), "w", &[256, 256], 1.0))
        };
        let reference = build();
        let stop = std::sync::atomic::AtomicBool::new(false);
        std::thread::scope(|s| {
            // Another thread reseeding and drawing from libtorch's generator all along.
            s.spawn(|| {
                while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                    tch::manual_seed(99);
                    let _ = Tensor::rand([1024], (Kind::Float, Device::Cpu));
                }
            });
            for _ in 0..20 {
                assert_eq!(build(), reference);
            }
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        });
    }
}
