//! The GASCN network (§3): a graph-attention encoder and an adaptive-grid decoder, with PCN's
//! PointNet encoder and folding decoder as ablation switches.
//!
//! Module tree (= checkpoint variable names):
//!
//! - `encoder` — [`encoder::GatEncoder`]: `gat/<i>` ([`gat::Gat`], Eq. 1–4), `cart` (`M_θ1`),
//!   `fuse` (`M_θ2`); or [`encoder::PointNetEncoder`]: `first`, `second`.
//! - `decoder` — [`decoder::AdaptiveGridDecoder`]: `coarse` (3 FC layers), `gcn`, `c_map`,
//!   `g_map`, `phi1`, `phi2` (normals), `phi_sigma` (log σ), `refine`; or
//!   [`folding::FoldingDecoder`]: `coarse`, `folding`.
//!
//! Inputs of different sizes are batched by padding: `[B, N, 3]` with `lengths[b]` valid
//! points at the front of cloud `b` (see [`graph`]). Padded rows never enter the kNN graph of a
//! valid point, the attention softmax or a max-pool, so each cloud's output does not depend on
//! its batch. With the GAT encoder every cloud needs at least `k + 1` points.

pub mod checkpoint;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod folding;
pub mod gat;
pub mod graph;
pub mod init;
pub mod mlp;
pub mod precision;
pub mod widen;

pub use checkpoint::{load_checkpoint, save_checkpoint};
pub use config::{DecoderKind, EncoderKind, ModelConfig};
pub use init::WeightInit;
pub use precision::Precision;

use crate::error::{Error, Result};
use decoder::AdaptiveGridDecoder;
use encoder::Encoder;
use folding::FoldingDecoder;
use std::collections::BTreeMap;
use tch::{nn, Kind, Tensor};

/// What the network produces for a batch.
#[derive(Debug)]
pub struct Output {
    /// `P_c [B, M, 3]`, the coarse cloud.
    pub coarse: Tensor,
    /// Unit normals of the coarse points `[B, M, 3]` (adaptive-grid decoder only).
    pub normals: Option<Tensor>,
    /// σ of the coarse points `[B, M]` (adaptive-grid decoder only).
    pub sigma: Option<Tensor>,
    /// `P_d [B, M·g², 3]`, the adaptive-grid samples before refinement (adaptive-grid only).
    pub dense: Option<Tensor>,
    /// `P_f [B, M·g², 3]`, the final cloud.
    pub fine: Tensor,
}

/// Either decoder, chosen by [`ModelConfig::decoder`].
#[derive(Debug)]
pub enum Decoder {
    /// The paper's decoder (boxed: it is much larger than the folding decoder).
    AdaptiveGrid(Box<AdaptiveGridDecoder>),
    /// PCN's folding decoder.
    Folding(FoldingDecoder),
}

/// The network.
#[derive(Debug)]
pub struct Gascn {
    /// The encoder, variables under `encoder`.
    pub encoder: Encoder,
    /// The decoder, variables under `decoder`.
    pub decoder: Decoder,
    config: ModelConfig,
    precision: Precision,
}

impl Gascn {
    /// Creates the network's variables under `vs` (`vs / "encoder"`, `vs / "decoder"`), their
    /// initial values drawn from `init` (the same seed gives the same weights, whatever else
    /// the process does; see [`init`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `cfg` fails [`ModelConfig::validate`].
    pub fn new(vs: &nn::Path, cfg: &ModelConfig, init: WeightInit) -> Result<Gascn> {
        cfg.validate()?;
        let encoder = Encoder::new(vs / "encoder", cfg, init);
        let decoder =
            match cfg.decoder {
                DecoderKind::AdaptiveGrid => Decoder::AdaptiveGrid(Box::new(
                    AdaptiveGridDecoder::new(vs / "decoder", cfg, init),
                )),
                DecoderKind::Folding => {
                    Decoder::Folding(FoldingDecoder::new(vs / "decoder", cfg, init))
                }
            };
        Ok(Gascn {
            encoder,
            decoder,
            config: cfg.clone(),
            precision: Precision::Fp32,
        })
    }

    /// The arithmetic of the Linear layers in [`Gascn::forward`], [`Gascn::encode`] and
    /// [`Gascn::decode`] (default fp32; see [`precision`]). Weights stay fp32 either way.
    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision;
    }

    /// Prepares the network for inference only in its precision: in bf16 the Linear weights
    /// are cast once here instead of on every call (same outputs; fp32: nothing to do). The
    /// network must not be trained or saved afterwards (its Linear layers no longer read the
    /// `VarStore`'s variables), nor switched to another precision.
    ///
    /// # Errors
    /// [`Error::Torch`] from libtorch.
    pub fn freeze_for_inference(&mut self) -> Result<()> {
        use precision::CastWeights;
        let kind = self.precision.kind();
        if kind == Kind::Float {
            return Ok(());
        }
        self.encoder.cast_weights(kind)?;
        match &mut self.decoder {
            Decoder::AdaptiveGrid(d) => d.cast_weights(kind),
            Decoder::Folding(d) => d.cast_weights(kind),
        }
    }

    /// The precision set by [`Gascn::set_precision`].
    #[must_use]
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The configuration the network was built from.
    #[must_use]
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Checks the input and lengths, zeroes padded rows, and returns
    /// `(xyz, lengths, mask)`.
    fn prepare(
        &self,
        input: &Tensor,
        lengths: Option<&[i64]>,
    ) -> Result<(Tensor, Vec<i64>, Option<Tensor>)> {
        let (b, n) = crate::knn::tensor::check_bn3(input, "input")?;
        let lens = graph::check_lengths(lengths, b, n, self.config.min_points())?;
        let xyz = if input.kind() == Kind::Float {
            input.shallow_clone()
        } else {
            input.f_to_kind(Kind::Float)?
        };
        let mask = graph::valid_mask(&lens, n, input.device())?;
        // Zero the padding so garbage (even NaN) there cannot reach any arithmetic.
        let xyz = match &mask {
            None => xyz,
            Some(m) => xyz.f_masked_fill(&m.f_logical_not()?.f_unsqueeze(-1)?, 0.0)?,
        };
        Ok((xyz, lens, mask))
    }

    /// `g_final` of each cloud.
    ///
    /// # Shapes
    /// `input [B, N, 3]` → `[B, latent]`.
    ///
    /// # Errors
    /// As [`Gascn::forward`].
    pub fn encode(&self, input: &Tensor, lengths: Option<&[i64]>) -> Result<Tensor> {
        let (xyz, lens, mask) = self.prepare(input, lengths)?;
        self.precision
            .scope(|| self.encoder.forward(&xyz, &lens, mask.as_ref()))
    }

    /// Completes a batch of partial clouds.
    ///
    /// `lengths[b]` is the number of valid points at the front of cloud `b` (None: all `N`);
    /// the rest is padding and may hold anything. Differentiable end to end except through
    /// the kNN indices.
    ///
    /// # Shapes
    /// `input [B, N, 3]` float → [`Output`] with `M = coarse`, `F = M·g²`.
    ///
    /// # Errors
    /// [`Error::Shape`] for an input that is not `[B, N, 3]` float; [`Error::InvalidArgument`]
    /// for `lengths` of the wrong count, above `N`, or below [`ModelConfig::min_points`] (a
    /// cloud of fewer than `k + 1` points); [`Error::NonFinite`] for a non-finite valid point
    /// (CPU); [`Error::Torch`] from libtorch.
    pub fn forward(&self, input: &Tensor, lengths: Option<&[i64]>) -> Result<Output> {
        let latent = self.encode(input, lengths)?;
        self.decode(&latent)
    }

    /// Decodes latent vectors.
    ///
    /// # Shapes
    /// `latent [B, latent]` → [`Output`].
    ///
    /// # Errors
    /// [`Error::Shape`] for a wrong latent width; [`Error::Torch`] from libtorch.
    pub fn decode(&self, latent: &Tensor) -> Result<Output> {
        let size = latent.size();
        if size.len() != 2 || size[1] != self.config.latent {
            return Err(Error::Shape {
                name: "latent",
                expected: format!("[B, {}]", self.config.latent),
                got: format!("{size:?}"),
            });
        }
        self.precision.scope(|| self.decode_in_scope(latent))
    }

    fn decode_in_scope(&self, latent: &Tensor) -> Result<Output> {
        match &self.decoder {
            Decoder::AdaptiveGrid(d) => {
                let o = d.forward(latent)?;
                Ok(Output {
                    coarse: o.coarse,
                    normals: Some(o.normals),
                    sigma: Some(o.sigma),
                    dense: Some(o.dense),
                    fine: o.fine,
                })
            }
            Decoder::Folding(d) => {
                let (coarse, fine) = d.forward(latent)?;
                Ok(Output {
                    coarse,
                    normals: None,
                    sigma: None,
                    dense: None,
                    fine,
                })
            }
        }
    }
}

/// Number of trainable scalars in `vs`.
#[must_use]
pub fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(Tensor::numel)
        .sum::<usize>() as i64
}

/// Trainable scalars per module prefix of `depth` path components (`depth = 1`: `encoder`,
/// `decoder`; `depth = 2`: `encoder.gat`, `decoder.coarse`, …), sorted by name.
#[must_use]
pub fn parameter_breakdown(vs: &nn::VarStore, depth: usize) -> BTreeMap<String, i64> {
    let mut out = BTreeMap::new();
    for (name, t) in vs.variables() {
        if !t.requires_grad() {
            continue;
        }
        let key: Vec<&str> = name.split('.').take(depth).collect();
        *out.entry(key.join(".")).or_insert(0) += t.numel() as i64;
    }
    out
}

#[cfg(test)]
mod tests;
