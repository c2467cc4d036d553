//! The graph attention layer of §3.1.2 (Veličković et al.), Eq. 1–4, on a kNN graph.

use super::graph::Graph;
use super::init::WeightInit;
use super::mlp::leaky_relu;
use super::precision;
use crate::error::Result;
use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

/// Configuration of a [`Gat`] layer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GatConfig {
    /// Input feature width `D` (3 for `H = xyz`).
    pub in_dim: i64,
    /// Output feature width `d`.
    pub out_dim: i64,
    /// Negative slope of the LeakyReLU in Eq. 2 and Eq. 4.
    pub negative_slope: f64,
}

impl Default for GatConfig {
    fn default() -> Self {
        GatConfig {
            in_dim: 3,
            out_dim: 64,
            negative_slope: 0.2,
        }
    }
}

/// One single-head GAT layer. Variables: `w [in, out]` (no bias, as in Eq. 1), `a_src [out]`
/// and `a_dst [out]`, the two halves of the attention vector `a`.
#[derive(Debug)]
pub struct Gat {
    w: Tensor,
    a_src: Tensor,
    a_dst: Tensor,
    negative_slope: f64,
}

impl Gat {
    /// Creates the layer's variables under `vs`, drawn from `init` (Glorot-uniform, as the GAT
    /// paper).
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &GatConfig, init: WeightInit) -> Gat {
        let d = cfg.out_dim;
        Gat {
            w: init.glorot(&vs, "w", &[cfg.in_dim, d], cfg.in_dim, d),
            a_src: init.glorot(&vs, "a_src", &[d], 2 * d, 1),
            a_dst: init.glorot(&vs, "a_dst", &[d], 2 * d, 1),
            negative_slope: cfg.negative_slope,
        }
    }

    /// `h_new` of every node.
    ///
    /// # Shapes
    /// `h [B, N, D]`, graph `[B, N, K]` → `[B, N, d]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] / [`crate::Error::Shape`] on mismatched shapes.
    pub fn forward(&self, h: &Tensor, graph: &Graph) -> Result<Tensor> {
        Ok(self.forward_with_attention(h, graph)?.0)
    }

    /// `h_new` and the attention weights `α` (each row sums to 1 over the `K` neighbours).
    ///
    /// # Shapes
    /// `h [B, N, D]`, graph `[B, N, K]` → `([B, N, d], α [B, N, K])`.
    ///
    /// # Errors
    /// As [`Gat::forward`].
    pub fn forward_with_attention(&self, h: &Tensor, graph: &Graph) -> Result<(Tensor, Tensor)> {
        let z = precision::matmul_f32(h, &self.w)?; // Eq. 1, [B, N, d]
                                                    // Eq. 2 without the [B, N, K, 2d] concatenation: aᵀ[z_i ‖ z_j] = a₁ᵀz_i + a₂ᵀz_j, so
                                                    // score every node once on each side and gather only the scalar of each neighbour.
        let s_dst = z.f_matmul(&self.a_src)?; // [B, N]: a₁ᵀz_i, the receiving node i
        let s_nb = graph.gather(&z.f_matmul(&self.a_dst)?)?; // [B, N, K]: a₂ᵀz_j
        let e = leaky_relu(&s_nb.f_add(&s_dst.f_unsqueeze(-1)?)?, self.negative_slope)?;
        let alpha = e.f_softmax(-1, None)?; // Eq. 3, over N(i) (self-loop included)
        let zj = graph.gather(&z)?; // [B, N, K, d]
        let agg = alpha.f_unsqueeze(2)?.f_matmul(&zj)?.f_squeeze_dim(2)?; // Σ_j α_ij z_j
        Ok((leaky_relu(&agg, self.negative_slope)?, alpha)) // Eq. 4
    }
}

impl precision::CastWeights for Gat {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        // `w` feeds the bf16 matrix product; the attention vectors stay fp32.
        self.w = precision::to_kind(&self.w, kind)?;
        Ok(())
    }
}
