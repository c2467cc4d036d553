//! Encoders: the paper's graph encoder (§3.1, Fig. 2) and PCN's PointNet encoder (ablation).
//! Both map a padded batch of partial clouds to the latent vector `g_final`.

use super::config::{EncoderKind, ModelConfig};
use super::gat::{Gat, GatConfig};
use super::graph::{knn_graph, masked_max, Graph};
use super::init::WeightInit;
use super::mlp::{Mlp, MlpConfig};
use super::precision::CastWeights;
use crate::error::Result;
use tch::{nn, Kind, Tensor};

/// The graph encoder of §3.1. Variables under `gat/<i>`, `cart` (`M_θ1`), `fuse` (`M_θ2`).
#[derive(Debug)]
pub struct GatEncoder {
    gat: Vec<Gat>,
    cart: Mlp,
    fuse: Mlp,
    k: usize,
}

impl GatEncoder {
    /// Creates the layers under `vs` from `cfg`'s encoder fields.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> GatEncoder {
        let s = cfg.negative_slope;
        let gat = (0..cfg.gat_layers)
            .map(|i| {
                let in_dim = if i == 0 { 3 } else { cfg.gat_dim };
                let c = GatConfig {
                    in_dim,
                    out_dim: cfg.gat_dim,
                    negative_slope: s,
                };
                Gat::new(&vs / "gat" / i, &c, init)
            })
            .collect();
        let cart = Mlp::new(
            &vs / "cart",
            &MlpConfig::new(3, &cfg.cart_mlp, true, s),
            init,
        );
        let d_cart = cart.out_dim();
        let fuse_in = 2 * (cfg.gat_dim + d_cart);
        let mut widths = cfg.fuse_hidden.clone();
        widths.push(cfg.latent);
        // No activation on the last layer: its max-pool is the latent, as in PCN.
        let fuse = Mlp::new(
            &vs / "fuse",
            &MlpConfig::new(fuse_in, &widths, false, s),
            init,
        );
        GatEncoder {
            gat,
            cart,
            fuse,
            k: cfg.k,
        }
    }

    /// Builds the input's kNN graph (§3.1.1; `k` neighbours + self-loop).
    ///
    /// # Errors
    /// As [`knn_graph`].
    pub fn graph(&self, xyz: &Tensor, lengths: &[i64]) -> Result<Graph> {
        knn_graph(xyz, lengths, self.k)
    }

    /// `F_graph`, the output of the GAT stack on `H = xyz` (Eq. 1–4).
    ///
    /// # Shapes
    /// `xyz [B, N, 3]` → `[B, N, d]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn f_graph(&self, xyz: &Tensor, graph: &Graph) -> Result<Tensor> {
        let mut h = xyz.shallow_clone();
        for layer in &self.gat {
            h = layer.forward(&h, graph)?;
        }
        Ok(h)
    }

    /// The first GAT layer's attention weights, for inspection.
    ///
    /// # Shapes
    /// `xyz [B, N, 3]` → `[B, N, k + 1]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn attention(&self, xyz: &Tensor, graph: &Graph) -> Result<Tensor> {
        match self.gat.first() {
            Some(l) => Ok(l.forward_with_attention(xyz, graph)?.1),
            None => Err(crate::Error::invalid("gat_layers", "no GAT layer")),
        }
    }

    /// `g_final`.
    ///
    /// # Shapes
    /// `xyz [B, N, 3]`, `mask [B, N]` (None: all valid) → `[B, latent]`.
    ///
    /// # Errors
    /// As [`knn_graph`]; [`crate::Error::Torch`] from libtorch.
    pub fn forward(&self, xyz: &Tensor, lengths: &[i64], mask: Option<&Tensor>) -> Result<Tensor> {
        let graph = self.graph(xyz, lengths)?;
        let f_graph = self.f_graph(xyz, &graph)?; // [B, N, d]
        let g_graph = masked_max(&f_graph, mask)?; // Eq. 5, [B, d]
        let f_cart = self.cart.forward(xyz)?; // Eq. 6, [B, N, d_cart]
        let g_cart = masked_max(&f_cart, mask)?; // Eq. 7
        let f_bar = Tensor::f_cat(&[f_graph, f_cart], -1)?;
        // Eq. 8 on [F̄ ‖ ḡ], ḡ = [g_graph ‖ g_cart] on every point (split first layer), and
        // its max-pool, whose backward only visits the rows holding a maximum.
        self.fuse
            .forward_max_pooled(&f_bar, &[&g_graph, &g_cart], mask)
    }
}

/// PCN's encoder: `first` (3→128→256), maxpool, concat the global to each point, `second`
/// (512→512→1024), maxpool. Variables under `first` and `second`.
#[derive(Debug)]
pub struct PointNetEncoder {
    first: Mlp,
    second: Mlp,
}

impl PointNetEncoder {
    /// Creates the layers under `vs`: `first` from `cfg.cart_mlp`, `second` from
    /// `cfg.fuse_hidden` then `cfg.latent`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> PointNetEncoder {
        let s = cfg.negative_slope;
        // PCN applies no activation to the last layer of either shared MLP.
        let first = Mlp::new(
            &vs / "first",
            &MlpConfig::new(3, &cfg.cart_mlp, false, s),
            init,
        );
        let mut widths = cfg.fuse_hidden.clone();
        widths.push(cfg.latent);
        let second_in = 2 * first.out_dim();
        let second = Mlp::new(
            &vs / "second",
            &MlpConfig::new(second_in, &widths, false, s),
            init,
        );
        PointNetEncoder { first, second }
    }

    /// The latent vector.
    ///
    /// # Shapes
    /// `xyz [B, N, 3]`, `mask [B, N]` → `[B, latent]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn forward(&self, xyz: &Tensor, mask: Option<&Tensor>) -> Result<Tensor> {
        let f = self.first.forward(xyz)?;
        let g = masked_max(&f, mask)?;
        self.second.forward_max_pooled(&f, &[&g], mask)
    }
}

/// Either encoder, chosen by [`ModelConfig::encoder`]. Variables under `encoder`.
#[derive(Debug)]
pub enum Encoder {
    /// The paper's graph encoder.
    Gat(GatEncoder),
    /// PCN's PointNet encoder.
    PointNet(PointNetEncoder),
}

impl Encoder {
    /// Creates the encoder `cfg.encoder` under `vs`, drawn from `init`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> Encoder {
        match cfg.encoder {
            EncoderKind::Gat => Encoder::Gat(GatEncoder::new(vs, cfg, init)),
            EncoderKind::PointNet => Encoder::PointNet(PointNetEncoder::new(vs, cfg, init)),
        }
    }

    /// `g_final`.
    ///
    /// # Shapes
    /// `xyz [B, N, 3]` (padded rows zeroed), `lengths` (B valid counts), `mask [B, N]` →
    /// `[B, latent]`.
    ///
    /// # Errors
    /// As [`GatEncoder::forward`].
    pub fn forward(&self, xyz: &Tensor, lengths: &[i64], mask: Option<&Tensor>) -> Result<Tensor> {
        match self {
            Encoder::Gat(e) => e.forward(xyz, lengths, mask),
            Encoder::PointNet(e) => e.forward(xyz, mask),
        }
    }
}

impl CastWeights for Encoder {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        match self {
            Encoder::Gat(e) => {
                e.gat.iter_mut().try_for_each(|g| g.cast_weights(kind))?;
                e.cart.cast_weights(kind)?;
                e.fuse.cast_weights(kind)
            }
            Encoder::PointNet(e) => {
                e.first.cast_weights(kind)?;
                e.second.cast_weights(kind)
            }
        }
    }
}
