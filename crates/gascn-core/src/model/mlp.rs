//! The point-wise shared MLP `M_θ` of PointNet (§3.1.3): Linear layers over the last
//! dimension, the same weights for every point, LeakyReLU between layers.

use super::precision;
use crate::error::Result;
use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

/// `max(x, slope·x)`: LeakyReLU with a chosen negative slope (tch's `leaky_relu` fixes 0.01).
///
/// # Errors
/// [`crate::Error::Torch`] from libtorch.
pub fn leaky_relu(x: &Tensor, negative_slope: f64) -> Result<Tensor> {
    Ok(x.f_maximum(&x.f_mul_scalar(negative_slope)?)?)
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
    /// Creates the layers under `vs`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &MlpConfig) -> Mlp {
        let mut d = cfg.in_dim;
        let layers = cfg
            .widths
            .iter()
            .enumerate()
            .map(|(i, &w)| {
                let l = nn::linear(&vs / i, d, w, Default::default());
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
        let n = self.layers.len();
        let mut h = x.shallow_clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = precision::linear(&h, &l.ws, l.bs.as_ref())?;
            if i + 1 < n || self.final_activation {
                h = leaky_relu(&h, self.negative_slope)?;
            }
        }
        // The chain may have run in bf16; what leaves an MLP is always fp32.
        precision::to_kind(&h, Kind::Float)
    }
}
