//! The paper's decoder (§3.2, Fig. 3): coarse points from three FC layers, a GCN over the
//! coarse kNN graph, the normal and σ decoders, the adaptive grid, and the refinement MLP.

use super::config::ModelConfig;
use super::graph::{knn_graph, Graph};
use super::init::WeightInit;
use super::mlp::{leaky_relu, Mlp, MlpConfig};
use super::precision::{self, CastWeights};
use crate::error::Result;
use crate::grid::{self, GridConfig};
use tch::{nn, Kind, Tensor};

/// The coarse decoder (§3.2.1, after PCN): FC layers `latent → … → 3·M`, LeakyReLU between.
/// Variables under `coarse/<i>`.
#[derive(Debug)]
pub struct CoarseDecoder {
    fc: Mlp,
    m: i64,
}

impl CoarseDecoder {
    /// Creates the layers under `vs`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> CoarseDecoder {
        let mut widths = cfg.coarse_fc.clone();
        widths.push(3 * cfg.coarse);
        let fc = Mlp::new(
            vs,
            &MlpConfig::new(cfg.latent, &widths, false, cfg.negative_slope),
            init,
        );
        CoarseDecoder { fc, m: cfg.coarse }
    }

    /// `P_c`.
    ///
    /// # Shapes
    /// `g_final [B, latent]` → `[B, M, 3]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn forward(&self, latent: &Tensor) -> Result<Tensor> {
        Ok(self.fc.forward(latent)?.f_view([-1, self.m, 3])?)
    }
}

/// One graph convolution (Kipf & Welling) on a kNN graph with self-loops: the row-normalised
/// adjacency `D⁻¹A` (every node has the same in-degree K, so it is the mean over the
/// neighbourhood), then a Linear layer and LeakyReLU. Variables `weight`, `bias`.
#[derive(Debug)]
pub struct Gcn {
    lin: nn::Linear,
    negative_slope: f64,
}

impl Gcn {
    /// Creates the layer under `vs`.
    #[must_use]
    pub fn new(
        vs: nn::Path,
        in_dim: i64,
        out_dim: i64,
        negative_slope: f64,
        init: WeightInit,
    ) -> Gcn {
        Gcn {
            lin: init.linear(&vs, in_dim, out_dim),
            negative_slope,
        }
    }

    /// `LeakyReLU(W · mean_{j ∈ N(i)} x_j + b)`.
    ///
    /// # Shapes
    /// `x [B, M, D]`, graph `[B, M, K]` → `[B, M, out]`.
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch.
    pub fn forward(&self, x: &Tensor, graph: &Graph) -> Result<Tensor> {
        let mean = graph.gather(x)?.f_mean_dim(2, false, None)?; // [B, M, D]
        let y = precision::linear(&mean, &self.lin.ws, self.lin.bs.as_ref())?;
        leaky_relu(&precision::to_kind(&y, Kind::Float)?, self.negative_slope)
    }
}

/// Every intermediate of the adaptive-grid decoder.
#[derive(Debug)]
pub struct AdaptiveGridOutput {
    /// `P_c [B, M, 3]`.
    pub coarse: Tensor,
    /// Unit normals `[B, M, 3]`.
    pub normals: Tensor,
    /// `σ [B, M]`, positive.
    pub sigma: Tensor,
    /// `P_d [B, M·g², 3]`, the adaptive-grid samples.
    pub dense: Tensor,
    /// `P_f [B, M·g², 3]`, the refined points.
    pub fine: Tensor,
}

/// log σ is clamped to this range before `exp`, so an untrained or diverging network cannot
/// produce σ = ∞ or 0 (the gradient is zero only outside it, far from any useful patch size).
pub const LOG_SIGMA_RANGE: (f64, f64) = (-10.0, 10.0);

/// The paper's decoder. Variables under `coarse`, `gcn`, `c_map`, `g_map`, `phi1` (`M_φ1`),
/// `phi2` (`M_φ2`), `phi_sigma` (`M_φσ`) and `refine`.
#[derive(Debug)]
pub struct AdaptiveGridDecoder {
    coarse: CoarseDecoder,
    gcn: Gcn,
    c_map: Mlp,
    g_map: Mlp,
    phi1: Mlp,
    phi2: Mlp,
    phi_sigma: Mlp,
    refine: Mlp,
    grid: GridConfig,
    coarse_k: usize,
}

impl AdaptiveGridDecoder {
    /// Creates the layers under `vs`.
    #[must_use]
    pub fn new(vs: nn::Path, cfg: &ModelConfig, init: WeightInit) -> AdaptiveGridDecoder {
        let s = cfg.negative_slope;
        let mlp = |name: &str, in_dim: i64, widths: &[i64], act: bool| {
            Mlp::new(&vs / name, &MlpConfig::new(in_dim, widths, act, s), init)
        };
        let with = |hidden: &[i64], out: i64| [hidden, &[out]].concat();
        let coarse = CoarseDecoder::new(&vs / "coarse", cfg, init);
        let gcn = Gcn::new(&vs / "gcn", 3, cfg.gcn_dim, s, init);
        let c_map = mlp("c_map", 3, &cfg.c_map, true);
        let g_map = mlp("g_map", cfg.latent, &cfg.g_map, true);
        let ctx = cfg.gcn_dim + c_map.out_dim() + g_map.out_dim(); // [C_local ‖ C_map ‖ G_map]
        let phi1 = mlp("phi1", ctx, &cfg.phi1, true);
        let n_imd = phi1.out_dim();
        let phi2 = mlp("phi2", n_imd, &with(&cfg.phi2_hidden, 3), false);
        let phi_sigma = mlp(
            "phi_sigma",
            n_imd + ctx,
            &with(&cfg.phi_sigma_hidden, 1),
            false,
        );
        let refine = mlp("refine", 6, &with(&cfg.refine_hidden, 3), false);
        AdaptiveGridDecoder {
            coarse,
            gcn,
            c_map,
            g_map,
            phi1,
            phi2,
            phi_sigma,
            refine,
            grid: cfg.grid(),
            coarse_k: cfg.coarse_k,
        }
    }

    /// Decodes `g_final`.
    ///
    /// # Shapes
    /// `g_final [B, latent]` → coarse `[B, M, 3]`, normals `[B, M, 3]`, σ `[B, M]`, dense and
    /// fine `[B, M·g², 3]` (the `g²` samples of each coarse point consecutive).
    ///
    /// # Errors
    /// [`crate::Error::Torch`] from libtorch; [`crate::Error::NonFinite`] when the coarse
    /// points are not finite (CPU graph build).
    pub fn forward(&self, latent: &Tensor) -> Result<AdaptiveGridOutput> {
        let coarse = self.coarse.forward(latent)?; // P_c [B, M, 3]
        let (b, m) = (coarse.size()[0], coarse.size()[1]);
        let graph = knn_graph(&coarse, &vec![m; b as usize], self.coarse_k)?;
        let c_local = self.gcn.forward(&coarse, &graph)?; // [B, M, gcn]
        let c_map = self.c_map.forward(&coarse)?; // [B, M, c]
        let g_map = self.g_map.forward(latent)?; // [B, g]
                                                 // The context [C_local ‖ C_map ‖ G_map] with G_map on every coarse point, passed as
                                                 // per-point part and global part (split first layers, see Mlp::forward_with_globals).
        let local = Tensor::f_cat(&[&c_local, &c_map], -1)?;
        let n_imd = self.phi1.forward_with_globals(&local, &[&g_map])?; // Eq. 9
        let raw = self.phi2.forward(&n_imd)?; // Eq. 10: M_φ2(N_imd) / ‖M_φ2(N_imd)‖
        let norm = raw
            .f_norm_scalaropt_dim(2.0, [-1i64].as_slice(), true)?
            .f_clamp_min(1e-8)?;
        let normals = raw.f_div(&norm)?;
        // Eq. 15: log σ = M_φσ(N_imd ‖ C_local ‖ C_map ‖ G_map).
        let log_sigma = self
            .phi_sigma
            .forward_with_globals(&Tensor::f_cat(&[&n_imd, &local], -1)?, &[&g_map])?
            .f_squeeze_dim(-1)?
            .f_clamp(LOG_SIGMA_RANGE.0, LOG_SIGMA_RANGE.1)?;
        let sigma = log_sigma.f_exp()?; // [B, M]
                                        // §3.2.2: meshgrid, σ-scaling, rotation onto the normal, translation to P_c.
        let dense = grid::tensor::densify(&coarse, &normals, &sigma, &self.grid)?;
        // §3.2.4: each dense point with its coarse point as positional embedding. The MLP
        // predicts a residual: at initialisation the fine cloud is the adaptive grid itself,
        // so the grid's structure is kept and the MLP only learns the deformation.
        let gg = self.grid.samples_per_point() as i64;
        let centers = coarse.f_repeat_interleave_self_int(gg, 1, Some(m * gg))?;
        let offset = self
            .refine
            .forward(&Tensor::f_cat(&[&dense, &centers], -1)?)?;
        let fine = dense.f_add(&offset)?;
        Ok(AdaptiveGridOutput {
            coarse,
            normals,
            sigma,
            dense,
            fine,
        })
    }
}

impl CastWeights for CoarseDecoder {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.fc.cast_weights(kind)
    }
}

impl CastWeights for AdaptiveGridDecoder {
    fn cast_weights(&mut self, kind: Kind) -> Result<()> {
        self.coarse.cast_weights(kind)?;
        self.gcn.lin.cast_weights(kind)?;
        for m in [
            &mut self.c_map,
            &mut self.g_map,
            &mut self.phi1,
            &mut self.phi2,
            &mut self.phi_sigma,
            &mut self.refine,
        ] {
            m.cast_weights(kind)?;
        }
        Ok(())
    }
}
