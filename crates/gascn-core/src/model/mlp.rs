//! The point-wise shared MLP `M_θ` of PointNet (§3.1.3): Linear layers over the last
//! dimension, the same weights for every point, LeakyReLU between layers.

use super::graph::masked_max;
use super::init::WeightInit;
use super::precision::{self, CastWeights};
use crate::error::Result;
use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

/// LeakyReLU with a chosen negative slope: `x` where `x > 0`, `slope·x` elsewhere; any shape,
/// the same shape and kind out.
///
/// libtorch's own `leaky_relu(x, slope)`, called through the C++ shim in `csrc/` because tch
/// binds it only with the slope fixed at 0.01. Its backward is one vectorised elementwise
/// kernel. The PReLU with a constant one-element weight that stood in for it until session 16
/// also reduces a weight gradient over the whole tensor, with a scalar kernel in bf16: 9 % of a
/// `cpu`-preset bf16 training step in `perf`, and 61 ms against 7 for one forward and backward
/// of a [131,072, 64] bf16 tensor on one thread. Where both are defined the values are the
/// same in fp32 (one f32 multiply by the slope); in bf16 PReLU rounded the slope itself to bf16
/// (0.2 → 0.2002), this computes `slope·x` in f32 and rounds the product once.
///
/// # Errors
/// [`crate::Error::Torch`] from libtorch (the C++ exception's message).
pub fn leaky_relu(x: &Tensor, negative_slope: f64) -> Result<Tensor> {
    crate::shim::leaky_relu(x, negative_slope)
}

/// Configuration of an [`Mlp`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Input width (the last dimension of the input).
    pub in_dim: i64,
    /// Output width of each Linear layer, in order; the last is the MLP's output width.
    pub widths: Vec<i64>,
    /// Apply the activation after the last layer too (feature MLPs) or not (MLPs that output
    /// coordinates, normals or log σ, and those whose output is max-pooled into a latent).
    pub final_activation: bool,
    /// LeakyReLU negative slope.
    pub negative_slope: f64,
}

impl Default for MlpConfig {
    fn default() -> Self {
        MlpConfig {
            in_dim: 3,
            widths: vec![64],
            final_activation: true,
            negative_slope: 0.2,
        }
    }
}

impl MlpConfig {
    /// A config from an input width and layer widths, with the given slope and final
    /// activation.
    #[must_use]
    pub fn new(in_dim: i64, widths: &[i64], final_activation: bool, negative_slope: f64) -> Self {
        MlpConfig {
            in_dim,
            widths: widths.to_vec(),
            final_activation,
            negative_slope,
        }
    }
}

/// A point-wise shared MLP. Layers are named `0`, `1`, … under its path.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
    final_activation: bool,
    negative_slope: f64,
}

impl Mlp {
    /// Creates the layers under `vs`, drawn from `init`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &MlpConfig, init: WeightInit) -> Mlp {
        let mut d = cfg.in_dim;
        let layers = cfg
            .widths
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let l = init.linear(&(&vs / i), d, w);
                d = w;
                l
            })
            .collect();
        Mlp {
            layers,
            final_activation: cfg.final_activation,
            negative_slope: cfg.negative_slope,
        }
    }

    /// The output width.
    #[must_use]
    pub fn out_dim(&self) -> i64 {
        self.layers.last().map_or(0, |l| l.ws.size()[0])
    }

    /// Applies the layers to the last dimension, in the thread's [`precision::Precision`]; the
    /// output is fp32.
    ///
    /// # Shapes
    /// `[..., in_dim] -> [..., widths.last()]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] when the last dimension is not `in_dim`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_with_globals(x, &[])
    }

    /// [`Mlp::forward`] of `[x ‖ g₁ ‖ g₂ …]` with every global vector repeated on each point,
    /// without building that input.
    ///
    /// The first layer's weight splits by columns as `[W_x | W_g₁ | …]`, so
    /// `W·[x ‖ g] = W_x·x + W_g·g`: each global's product is computed once per cloud and
    /// added to every point. The PCN-style encoders and decoders concatenate a global vector
    /// of hundreds of values to thousands of points; repeating it cost a copy of the widest
    /// tensor of the step and half of the first layer's arithmetic. Same values as the
    /// concatenated form up to rounding order; same weights (one `[out, in]` matrix).
    ///
    /// # Shapes
    /// `x [B, N, F]`, `globals[i] [B, G_i]` with `F + Σ G_i = in_dim` → `[B, N, widths.last()]`.
    ///
    /// # Errors
    /// [`crate::Error::Shape`] when the widths do not add up to `in_dim`;
    /// [`crate::Error::Torch`] from libtorch.
    pub fn forward_with_globals(&self, x: &Tensor, globals: &[&Tensor]) -> Result<Tensor> {
        if self.layers.is_empty() {
            return Ok(x.shallow_clone());
        }
        let h = self.leading_layers(x, globals, self.layers.len())?;
        // The chain may have run in bf16; what leaves an MLP is always fp32.
        precision::to_kind(&h, Kind::Float)
    }

    /// [`masked_max`] over the points of [`Mlp::forward_with_globals`] — the max-pool of a
    /// PointNet encoder — with the same values and a backward that only touches the rows
    /// holding a maximum.
    ///
    /// The max-pool's gradient is zero on every point that does not hold some channel's
    /// maximum: at most `out` rows per cloud, not `N`, take part in the backward. Autograd
    /// cannot see that and pays dense products over all `N` rows for every layer (in the
    /// `cpu` preset's encoder, 176 → 256 → 512 on 2,048 points × 8 clouds: the widest
    /// backward of the step). So the MLP runs on every point without autograd, to find the
    /// values and the row of each channel's maximum, and autograd sees only the chosen rows:
    /// the output is `values + (ŷ − detach(ŷ))`, with `ŷ[o]` channel `o` recomputed on its
    /// own row, whose value is exactly zero and whose gradient is the max-pool's. Values and
    /// gradients agree with the plain form up to rounding (a tie sends the gradient to one
    /// row, where `amax` splits it); without autograd (inference) it is the plain form.
    ///
    /// # Shapes
    /// `x [B, N, F]`, `globals[i] [B, G_i]`, `mask [B, N]` bool (true = valid point, at
    /// least one per cloud) → `[B, widths.last()]`, fp32.
    ///
    /// # Errors
    /// As [`Mlp::forward_with_globals`].
    pub fn forward_max_pooled(
        &self,
        x: &Tensor,
        globals: &[&Tensor],
        mask: Option<&Tensor>,
    ) -> Result<Tensor> {
        let n = self.layers.len();
        let weights = self
            .layers
            .iter()
            .flat_map(|l| std::iter::once(&l.ws).chain(&l.bs));
        let inputs = std::iter::once(x)
            .chain(globals.iter().copied())
            .chain(weights);
        if n < 2 || !records_gradient(inputs)? {
            return masked_max(&self.forward_with_globals(x, globals)?, mask);
        }
        let last = &self.layers[n - 1];
        let activate = |y: Tensor| -> Result<Tensor> {
            if self.final_activation {
                leaky_relu(&y, self.negative_slope)
            } else {
                Ok(y)
            }
        };
        // Every point without autograd: the values, and the row of each channel's maximum.
        // The last layer is computed transposed, `[B, out, N]`, so that the max runs along
        // contiguous memory: libtorch's max-with-index along the middle dimension of
        // `[8, 2048, 512]` takes 15 ms on 2 cores, along the last one 5 ms.
        let (values, rows) = tch::no_grad(|| -> Result<(Tensor, Tensor)> {
            let h = self.leading_layers(x, globals, n - 1)?; // [B, N, C]
            let mut y = precision::matmul_f32(&last.ws, &h.f_transpose(1, 2)?)?; // [B, out, N]
            if let Some(bs) = &last.bs {
                y = y.f_add(&precision::to_kind(bs, Kind::Float)?.f_unsqueeze(-1)?)?;
            }
            let y = activate(y)?;
            let y = match mask {
                None => y,
                Some(m) => {
                    y.f_masked_fill(&m.f_logical_not()?.f_unsqueeze(1)?, f64::NEG_INFINITY)?
                }
            };
            Ok(y.f_max_dim(-1, false)?) // [B, out] each
        })?;
        // Autograd sees the chosen rows only: the leading layers again on them (channel o's
        // row in row o), then each channel's own dot product of the last layer.
        let (b, out, f) = (values.size()[0], values.size()[1], x.size()[2]);
        let x_chosen = x.f_gather(
            1,
            &rows.f_unsqueeze(-1)?.f_expand([b, out, f], false)?,
            false,
        )?;
        let chosen = self.leading_layers(&x_chosen, globals, n - 1)?;
        let chosen = precision::to_kind(&chosen, Kind::Float)?; // [B, out, C]: row of each maximum
        let ws = precision::to_kind(&last.ws, Kind::Float)?; // [out, C]
        let mut y = chosen.f_mul(&ws.f_unsqueeze(0)?)?.f_sum_dim_intlist(
            [-1i64].as_slice(),
            false,
            None::<Kind>,
        )?;
        if let Some(bs) = &last.bs {
            y = y.f_add(&precision::to_kind(bs, Kind::Float)?)?;
        }
        let y = activate(y)?;
        Ok(values.f_add(&y.f_sub(&y.f_detach()?)?)?)
    }

    /// The first `count` (≥ 1) layers, each but the MLP's last followed by the activation (the
    /// last too when `final_activation`), in the current precision's kind.
    fn leading_layers(&self, x: &Tensor, globals: &[&Tensor], count: usize) -> Result<Tensor> {
        let n = self.layers.len();
        let first = &self.layers[0];
        let in_dim = first.ws.size()[1];
        let fx = x.size().last().copied().unwrap_or(0);
        let total = fx + globals.iter().map(|g| g.size()[1]).sum::<i64>();
        if total != in_dim || (!globals.is_empty() && x.dim() != 3) {
            return Err(crate::Error::Shape {
                name: "x",
                expected: format!("[B, N, F] and globals [B, G] with F + ΣG = {in_dim}"),
                got: format!(
                    "{:?} and {:?}",
                    x.size(),
                    globals.iter().map(|g| g.size()).collect::<Vec<_>>()
                ),
            });
        }
        let mut h = if globals.is_empty() {
            precision::linear(x, &first.ws, first.bs.as_ref())?
        } else {
            let local = precision::linear(x, &first.ws.f_narrow(1, 0, fx)?, first.bs.as_ref())?;
            let mut offset = fx;
            let mut per_cloud: Option<Tensor> = None;
            for g in globals {
                let width = g.size()[1];
                let w = first.ws.f_narrow(1, offset, width)?;
                let part = precision::linear(g, &w, None)?; // [B, out]
                offset += width;
                per_cloud = Some(match per_cloud {
                    None => part,
                    Some(sum) => sum.f_add(&part)?,
                });
            }
            match per_cloud {
                Some(p) => local.f_add(&p.f_unsqueeze(1)?)?,
                None => local,
            }
        };
        for (i, l) in self.layers.iter().enumerate().take(count) {
            if i > 0 {
                h = precision::linear(&h, &l.ws, l.bs.as_ref())?;
            }
            if i + 1 < n || self.final_activation {
                h = leaky_relu(&h, self.negative_slope)?;
            }
        }
        Ok(h)
    }
}

/// Whether an operation on any of `inputs` is recorded for autograd now: an input requires
/// a gradient and autograd is on (not inside `tch::no_grad`).
fn records_gradient<'a>(inputs: impl IntoIterator<Item = &'a Tensor>) -> Result<bool> {
    if !inputs.into_iter().any(Tensor::requires_grad) {
        return Ok(false);
    }
    // tch does not expose libtorch's grad mode; an operation's output tells. (Not a view:
    // a view of a tensor that requires a gradient requires one even under no_grad.)
    let probe = Tensor::f_zeros([1], (Kind::Float, tch::Device::Cpu))?.set_requires_grad(true);
    Ok(probe.f_mul_scalar(1.0)?.requires_grad())
}

impl CastWeights for Mlp {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.layers
            .iter_mut()
            .try_for_each(|l| l.cast_weights(kind))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::init::test_tensor;
    use tch::Device;

    /// The fused kernel against its definition, `max(x, slope·x)`: value for value in fp32,
    /// within the bf16-rounded slope in bf16; and its gradient: 1 above zero, the slope below.
    #[test]
    fn leaky_relu_matches_max_definition() {
        let x = test_tensor(&[4, 33, 17], 3, true).to_kind(Kind::Float);
        let got = leaky_relu(&x, 0.2).unwrap();
        assert!(got.equal(&x.maximum(&(&x * 0.2))));
        let xb = x.to_kind(Kind::BFloat16);
        let got = leaky_relu(&xb, 0.2).unwrap();
        assert_eq!(got.kind(), Kind::BFloat16);
        let want = x.maximum(&(&x * 0.2));
        assert!(got.to_kind(Kind::Float).allclose(&want, 1e-2, 1e-2, false));
        let x = Tensor::from_slice(&[-2.0f32, -0.5, 0.5, 3.0]).set_requires_grad(true);
        leaky_relu(&x, 0.2).unwrap().sum(Kind::Float).backward();
        let g = Vec::<f32>::try_from(&x.grad()).unwrap();
        assert_eq!(g, [0.2, 0.2, 1.0, 1.0]);
    }

    /// The shim against the PReLU with a constant weight that it replaced: the same values and
    /// the same input gradient for an arbitrary upstream gradient, in fp32.
    #[test]
    fn leaky_relu_matches_prelu_forward_and_backward() {
        let x = test_tensor(&[3, 50, 64], 5, true)
            .to_kind(Kind::Float)
            .set_requires_grad(true);
        let up = test_tensor(&[3, 50, 64], 6, true).to_kind(Kind::Float);
        let y = leaky_relu(&x, 0.2).unwrap();
        (&y * &up).sum(Kind::Float).backward();
        let g_shim = x.grad().copy();
        let _ = x.grad().zero_();
        let w = Tensor::full([1], 0.2, (Kind::Float, Device::Cpu));
        let y_prelu = x.prelu(&w);
        (&y_prelu * &up).sum(Kind::Float).backward();
        assert!(y.equal(&y_prelu));
        assert!(g_shim.equal(&x.grad()));
    }

    /// libtorch's error comes back as an `Err` with its message, not a crash: leaky_relu is
    /// not defined for integer tensors.
    #[test]
    fn leaky_relu_reports_libtorch_errors() {
        let x = Tensor::from_slice(&[-2i64, 3]);
        let err = leaky_relu(&x, 0.2).unwrap_err().to_string();
        assert!(err.contains("leaky_relu") || err.contains("Long"), "{err}");
    }

    /// The split first layer against the concatenated input it stands for, values and
    /// gradients, in fp32 and bf16.
    #[test]
    fn globals_split_matches_concatenation() {
        let vs = nn::VarStore::new(Device::Cpu);
        let mlp = Mlp::new(
            vs.root(),
            &MlpConfig::new(7 + 4 + 2, &[16, 5], false, 0.2),
            WeightInit::new(5),
        );
        let x = test_tensor(&[3, 11, 7], 51, true).to_kind(Kind::Float);
        let g1 = test_tensor(&[3, 4], 52, true).to_kind(Kind::Float);
        let g2 = test_tensor(&[3, 2], 53, true).to_kind(Kind::Float);
        let repeated = Tensor::cat(
            &[
                x.shallow_clone(),
                g1.unsqueeze(1).expand([-1, 11, -1], false),
                g2.unsqueeze(1).expand([-1, 11, -1], false),
            ],
            -1,
        );
        for p in [precision::Precision::Fp32, precision::Precision::Bf16] {
            let (want, got) = p.scope(|| {
                (
                    mlp.forward(&repeated).unwrap(),
                    mlp.forward_with_globals(&x, &[&g1, &g2]).unwrap(),
                )
            });
            let tol = if p == precision::Precision::Fp32 {
                1e-5
            } else {
                5e-2
            };
            assert!(got.allclose(&want, tol, tol, false), "{p}");
        }
        let grads = |y: Tensor| {
            for v in vs.trainable_variables() {
                let mut v = v;
                v.zero_grad();
            }
            y.square().sum(Kind::Float).backward();
            vs.trainable_variables()
                .iter()
                .map(Tensor::grad)
                .collect::<Vec<_>>()
        };
        let want = grads(mlp.forward(&repeated).unwrap());
        let got = grads(mlp.forward_with_globals(&x, &[&g1, &g2]).unwrap());
        for (a, b) in want.iter().zip(&got) {
            assert!(a.allclose(b, 1e-4, 1e-4, false));
        }
        assert!(
            mlp.forward_with_globals(&x, &[&g1]).is_err(),
            "widths must add up"
        );
    }

    #[test]
    fn max_pooled_matches_masked_max_of_the_forward() {
        let vs = nn::VarStore::new(Device::Cpu);
        for final_activation in [false, true] {
            let mlp = Mlp::new(
                &vs.root() / u8::from(final_activation),
                &MlpConfig::new(7 + 4, &[16, 12, 9], final_activation, 0.2),
                WeightInit::new(6),
            );
            let x = test_tensor(&[3, 21, 7], 61, true)
                .to_kind(Kind::Float)
                .set_requires_grad(true);
            let g = test_tensor(&[3, 4], 62, true).to_kind(Kind::Float);
            let lengths = Tensor::from_slice(&[21i64, 13, 5]);
            let mask = Tensor::arange(21, (Kind::Int64, Device::Cpu))
                .unsqueeze(0)
                .lt_tensor(&lengths.unsqueeze(1));
            for p in [precision::Precision::Fp32, precision::Precision::Bf16] {
                let (want, got) = p.scope(|| {
                    (
                        masked_max(&mlp.forward_with_globals(&x, &[&g]).unwrap(), Some(&mask))
                            .unwrap(),
                        mlp.forward_max_pooled(&x, &[&g], Some(&mask)).unwrap(),
                    )
                });
                let tol = if p == precision::Precision::Fp32 {
                    1e-6
                } else {
                    5e-2
                };
                assert!(got.allclose(&want, tol, tol, false), "{p}");
                let inference = tch::no_grad(|| {
                    p.scope(|| mlp.forward_max_pooled(&x, &[&g], Some(&mask)).unwrap())
                });
                assert!(inference.equal(&want), "{p}: without autograd");
                assert!(!inference.requires_grad() && got.requires_grad());
            }
            // Gradients of a loss on the pooled vector, to the weights and to the input:
            // the padded points (beyond each cloud's length) get none.
            let grads = |y: Tensor| {
                let mut all = vs.trainable_variables();
                all.push(x.shallow_clone());
                for v in &mut all {
                    v.zero_grad();
                }
                (y.square().sum(Kind::Float) + y.sum(Kind::Float)).backward();
                all.iter().map(Tensor::grad).collect::<Vec<_>>()
            };
            let want = grads(
                masked_max(&mlp.forward_with_globals(&x, &[&g]).unwrap(), Some(&mask)).unwrap(),
            );
            let got = grads(mlp.forward_max_pooled(&x, &[&g], Some(&mask)).unwrap());
            for (a, b) in want.iter().zip(&got) {
                assert!(a.allclose(b, 1e-5, 1e-5, false), "{a} vs {b}");
            }
            let x_grad = got.last().unwrap();
            assert_eq!(
                x_grad.narrow(1, 5, 16).get(2).abs().max().double_value(&[]),
                0.0
            );
            assert!(x_grad.abs().max().double_value(&[]) > 0.0);
        }
    }
}
