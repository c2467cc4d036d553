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
        let (b, m) = (coarse.size()[0], coarse.size()[1]);
        let gg = self.grid.samples_per_point() as i64;
        let f = m * gg;
        let offsets: Vec<f32> = self.grid.offsets().into_iter().flatten().collect();
        let grid = Tensor::f_from_slice(&offsets)?
            .f_to_kind(latent.kind())?
            .f_to(latent.device())?
            .f_view([1, 1, gg, 2])?
            .f_expand([b, m, gg, 2], false)?
            .f_reshape([b, f, 2])?;
        let centers = coarse.f_repeat_interleave_self_int(gg, 1, Some(f))?; // [B, F, 3]
                                                                            // [grid ‖ centre ‖ latent] per fine point, the latent as a global (not repeated on
                                                                            // each of the M·g² points: that input alone was 0.5 GB at PCN's widths, batch 8).
        let feat = Tensor::f_cat(&[&grid, &centers], -1)?;
        let fine = centers.f_add(&self.folding.forward_with_globals(&feat, &[latent])?)?;
        Ok((coarse, fine))
    }
}

impl CastWeights for FoldingDecoder {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.coarse.cast_weights(kind)?;
        self.folding.cast_weights(kind)
    }
}
