//! PCN's folding decoder (the ablation of the adaptive grid): the same coarse FC decoder, then
//! a fixed `g × g` 2-D grid around every coarse point, "folded" by an MLP of
//! `[grid coordinate ‖ coarse point ‖ latent]` into a residual added to the coarse point.

use super::config::ModelConfig;
use super::decoder::CoarseDecoder;
use super::init::WeightInit;
use super::mlp::{Mlp, MlpConfig};
use super::precision::CastWeights;
use crate::error::Result;
use crate::grid::GridConfig;
use tch::{nn, Kind, Tensor};

/// The folding decoder. Variables under `coarse` and `folding`.
#[derive(Debug)]
pub struct FoldingDecoder {
    coarse: CoarseDecoder,
    folding: Mlp,
    grid: GridConfig,
}

impl FoldingDecoder {
    /// Creates the layers under `vs`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> FoldingDecoder {
        let coarse = CoarseDecoder::new(&vs / "coarse", cfg, init);
        let widths = [&cfg.folding_hidden[..], &[3]].concat();
        let folding = Mlp::new(
            &vs / "folding",
            &MlpConfig::new(2 + 3 + cfg.latent, &widths, false, cfg.negative_slope),
            init,
        );
        FoldingDecoder {
            coarse,
            folding,
            grid: cfg.grid(),
        }
    }

    /// `(coarse [B, M, 3], fine [B, M·g², 3])`, the `g²` points of each coarse point consecutive
    /// (as the adaptive grid).
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn forward(&self, latent: &Tensor) -> Result<(Tensor, Tensor)> {
        let coarse = self.coarse.forward(latent)?;
        let m = coarse.size()[1];
        let gg = self.grid.samples_per_point() as i64;
        let f = m * gg;
        let offsets: Vec<f32> = self.grid.offsets().into_iter().flatten().collect();
        // [grid ‖ centre ‖ latent] per fine point, computed as one product per grid offset,
        // one per coarse point and one per cloud (Mlp::forward_pairs): neither the latent
        // (0.5 GB at PCN's widths, batch 8) nor the grid-and-centre pairs are materialised.
        let grid = Tensor::f_from_slice(&offsets)?
            .f_to_kind(latent.kind())?
            .f_to(latent.device())?
            .f_view([gg, 2])?;
        let centers = coarse.f_repeat_interleave_self_int(gg, 1, Some(f))?; // [B, F, 3]
        let fine = centers.f_add(&self.folding.forward_pairs(&grid, &coarse, &[latent])?)?;
        Ok((coarse, fine))
    }
}

impl CastWeights for FoldingDecoder {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.coarse.cast_weights(kind)?;
        self.folding.cast_weights(kind)
    }
}
