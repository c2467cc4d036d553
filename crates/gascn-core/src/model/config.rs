//! [`ModelConfig`]: every size of the network as a value, with the presets.
//!
//! The paper fixes k = 20, 1,024 coarse points, a coarse graph of 5 neighbours and a 4 × 4 grid
//! of side 0.1 (§4.1), and reports 9.60M trainable parameters (Table 2), but gives no layer
//! widths. [`ModelConfig::paper`] chooses PCN-like widths (PCN's encoder and coarse decoder
//! sizes, 256/512/1024-wide heads) so that the count lands on 9.60M; see its docs.

use crate::error::{Error, Result};
use crate::grid::GridConfig;
use serde::{Deserialize, Serialize};

/// Which encoder turns the input cloud into the latent vector `g_final`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EncoderKind {
    /// The paper's graph encoder (§3.1): GAT on a kNN graph plus a Cartesian MLP branch.
    #[default]
    Gat,
    /// PCN's PointNet encoder (the ablation): shared MLP, maxpool, concat, shared MLP, maxpool.
    #[serde(rename = "pointnet")]
    PointNet,
}

/// Which decoder turns `g_final` into the coarse and fine clouds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DecoderKind {
    /// The paper's decoder (§3.2): coarse points, normals and σ, adaptive grid, refinement.
    #[default]
    AdaptiveGrid,
    /// PCN's folding decoder (the ablation): a fixed 2-D grid folded around each coarse point.
    Folding,
}

impl std::str::FromStr for EncoderKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "gat" => Ok(EncoderKind::Gat),
            "pointnet" => Ok(EncoderKind::PointNet),
            _ => Err(Error::invalid(
                "encoder",
                format!("{s:?}: expected gat or pointnet"),
            )),
        }
    }
}

impl std::str::FromStr for DecoderKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "adaptive-grid" => Ok(DecoderKind::AdaptiveGrid),
            "folding" => Ok(DecoderKind::Folding),
            _ => Err(Error::invalid(
                "decoder",
                format!("{s:?}: expected adaptive-grid or folding"),
            )),
        }
    }
}

/// Every size of the network. MLP width lists give the output width of each Linear layer in
/// order; "hidden" lists are followed by a fixed-size output layer (3 for coordinates and
/// normals, 1 for log σ, `3·coarse` for the coarse decoder, `latent` for `M_θ2`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Encoder architecture.
    pub encoder: EncoderKind,
    /// Decoder architecture.
    pub decoder: DecoderKind,
    /// Neighbours per input point in the encoder's kNN graph, *not* counting the self-loop
    /// (the paper's 20): each neighbourhood has `k + 1` nodes, so a cloud needs `k + 1` points.
    pub k: usize,
    /// Number of stacked GAT layers (the paper uses one); all but the first map
    /// `gat_dim → gat_dim`.
    pub gat_layers: usize,
    /// `d`: width of `F_graph`, the GAT output (§3.1.2).
    pub gat_dim: i64,
    /// `M_θ1` widths, `3 → … → d_cart` (`F_cart`, §3.1.3). For the PointNet encoder: its first
    /// shared MLP (PCN: 128, 256).
    pub cart_mlp: Vec<i64>,
    /// `M_θ2` hidden widths before the `latent`-wide output. For the PointNet encoder: the hidden
    /// widths of its second shared MLP (PCN: 512).
    pub fuse_hidden: Vec<i64>,
    /// Width of the latent vector `g_final`.
    pub latent: i64,
    /// `M`: number of coarse points `P_c` (the paper's 1,024).
    pub coarse: i64,
    /// Hidden widths of the coarse decoder's fully connected layers (the paper: three FC
    /// layers, so two hidden widths then `3·coarse`).
    pub coarse_fc: Vec<i64>,
    /// Neighbours per coarse point in the decoder's graph, not counting the self-loop (the
    /// paper's 5).
    pub coarse_k: usize,
    /// Width of `C_local`, the output of the one GCN layer on the coarse graph.
    pub gcn_dim: i64,
    /// `C_map` widths, `3 → …` (MLP of the coarse coordinates).
    pub c_map: Vec<i64>,
    /// `G_map` widths, `latent → …` (MLP of `g_final`, repeated per coarse point).
    pub g_map: Vec<i64>,
    /// `M_φ1` widths: `[C_local ‖ C_map ‖ G_map] → … → N_imd`.
    pub phi1: Vec<i64>,
    /// `M_φ2` hidden widths before the 3-wide normal output.
    pub phi2_hidden: Vec<i64>,
    /// `M_φσ` hidden widths before the 1-wide log σ output (the paper: three layers).
    pub phi_sigma_hidden: Vec<i64>,
    /// `g`: adaptive-grid (or folding-grid) samples per axis; `g²` fine points per coarse point.
    pub grid_size: usize,
    /// `l`: the grid's side before σ scaling (the paper's 0.1).
    pub grid_side: f32,
    /// Hidden widths of the refinement MLP `[dense ‖ coarse] → … → 3` (the paper: three
    /// point-wise layers).
    pub refine_hidden: Vec<i64>,
    /// Hidden widths of PCN's folding MLP `[grid ‖ coarse ‖ latent] → … → 3`.
    pub folding_hidden: Vec<i64>,
    /// Negative slope of every LeakyReLU (0.2, GAT's choice).
    pub negative_slope: f64,
}

impl Default for ModelConfig {
    /// [`ModelConfig::paper`].
    fn default() -> Self {
        ModelConfig::paper()
    }
}

/// The names [`ModelConfig::preset`] accepts.
pub const PRESETS: [&str; 6] = ["paper", "bottle", "cpu", "small", "tiny", "pcn"];

impl ModelConfig {
    /// The paper's network: k = 20, one GAT layer, 1,024 coarse points, coarse graph k = 5,
    /// 4 × 4 grid of side 0.1 → 16,384 fine points.
    ///
    /// Widths (not given by the paper; chosen PCN-like so the count matches Table 2):
    /// GAT d = 256; `M_θ1` 3→128→256; `M_θ2` 1024→512→1024 (latent 1024); coarse FC
    /// 1024→1024→1280→3072; GCN 3→128; `C_map` 3→128→256; `G_map` 1024→512→256;
    /// `M_φ1` 640→512→512; `M_φ2` 512→256→3; `M_φσ` 1152→512→256→1; refinement
    /// 6→256→256→3. Trainable parameters: 9,585,159 (Table 2: 9.60M, −0.16 %).
    ///
    /// Where the parameters sit decides the speed: the refinement runs on every one of the
    /// 16,384 fine points, the coarse FC once per cloud. A 1024-wide refinement would cost
    /// 35 GFLOP per cloud (≈ 250 ms on 2 CPU cores) for 1M parameters; the same million in the
    /// coarse FC costs 1 MFLOP. So the refinement is 256 wide and the coarse FC carries the
    /// rest of the Table 2 budget.
    #[must_use]
    pub fn paper() -> Self {
        ModelConfig {
            encoder: EncoderKind::Gat,
            decoder: DecoderKind::AdaptiveGrid,
            k: 20,
            gat_layers: 1,
            gat_dim: 256,
            cart_mlp: vec![128, 256],
            fuse_hidden: vec![512],
            latent: 1024,
            coarse: 1024,
            coarse_fc: vec![1024, 1280],
            coarse_k: 5,
            gcn_dim: 128,
            c_map: vec![128, 256],
            g_map: vec![512, 256],
            phi1: vec![512, 512],
            phi2_hidden: vec![256],
            phi_sigma_hidden: vec![512, 256],
            grid_size: 4,
            grid_side: 0.1,
            refine_hidden: vec![256, 256],
            folding_hidden: vec![512, 512],
            negative_slope: 0.2,
        }
    }

    /// The bottle model: as [`ModelConfig::paper`] with a 3 × 3 grid → 9,216 fine points
    /// (the ShapeNet Bottle ground truth size). Same parameter count as `paper`.
    #[must_use]
    pub fn bottle() -> Self {
        ModelConfig {
            grid_size: GridConfig::BOTTLE.size,
            grid_side: GridConfig::BOTTLE.side,
            ..ModelConfig::paper()
        }
    }

    /// PCN (Yuan et al. 2018) as an ablation of this network: PointNet encoder 3→128→256,
    /// concat → 512→1024; coarse FC 1024→1024→1024→3072; folding MLP 1029→512→512→3 on a
    /// 4 × 4 grid → 16,384 fine points. 6,861,059 trainable parameters (PCN: 6.85M).
    #[must_use]
    pub fn pcn() -> Self {
        ModelConfig {
            encoder: EncoderKind::PointNet,
            decoder: DecoderKind::Folding,
            coarse_fc: vec![1024, 1024],
            ..ModelConfig::paper()
        }
    }

    /// A CPU-trainable model: k = 12, 256 coarse points, 4 × 4 grid → 4,096 fine points, GAT
    /// d = 32, `M_θ1` 3→32→64, `M_θ2` 192→128→256 (latent 256), coarse FC 256→256→256→768,
    /// GCN 32, `C_map` 32→64, `G_map` 128→64, `M_φ1` 128→128, `M_φ2` 64→3, `M_φσ` 128→64→1,
    /// refinement 64→64→3. 528,295 trainable parameters. For experiments on a laptop.
    #[must_use]
    pub fn small() -> Self {
        ModelConfig {
            k: 12,
            gat_dim: 32,
            cart_mlp: vec![32, 64],
            fuse_hidden: vec![128],
            latent: 256,
            coarse: 256,
            coarse_fc: vec![256, 256],
            gcn_dim: 32,
            c_map: vec![32, 64],
            g_map: vec![128, 64],
            phi1: vec![128, 128],
            phi2_hidden: vec![64],
            phi_sigma_hidden: vec![128, 64],
            refine_hidden: vec![64, 64],
            folding_hidden: vec![64, 64],
            ..ModelConfig::paper()
        }
    }

    /// The CPU-trainable model with the paper's output: k = 12, 1,024 coarse points, 4 × 4
    /// grid → 16,384 fine points, as [`ModelConfig::paper`] in structure.
    ///
    /// Widths: GAT d = 48; `M_θ1` 3→64→128; `M_θ2` 304→256→512 (latent 512); coarse FC
    /// 512→512→512→3072; GCN 32; `C_map` 32→64; `G_map` 128→64; `M_φ1` 160→128→128; `M_φ2`
    /// 64→3; `M_φσ` 64→32→1; refinement 64→64→3.
    ///
    /// Why these: on a 2-core CPU a training step is paid per point, not per parameter. The
    /// coarse FC runs once per cloud, so it carries most of the weights (1024 coarse points
    /// need a 3,072-wide output layer); everything that runs on the 16,384 fine points (the
    /// grid and the refinement) is kept narrow, and the encoder on 2,048 input points is 1.5×
    /// `small`'s width. 1,024 coarse points (not `small`'s 256) is what lets the output follow
    /// thin and flat parts: a coarse point per ~3 % of the object's surface instead of ~0.4 %.
    #[must_use]
    pub fn cpu() -> Self {
        ModelConfig {
            k: 12,
            gat_dim: 48,
            cart_mlp: vec![64, 128],
            fuse_hidden: vec![256],
            latent: 512,
            coarse: 1024,
            coarse_fc: vec![512, 512],
            gcn_dim: 32,
            c_map: vec![32, 64],
            g_map: vec![128, 64],
            phi1: vec![128, 128],
            phi2_hidden: vec![64],
            phi_sigma_hidden: vec![64, 32],
            refine_hidden: vec![64, 64],
            folding_hidden: vec![64, 64],
            ..ModelConfig::paper()
        }
    }

    /// A very small model for tests: k = 8, 32 coarse points, 2 × 2 grid → 128 fine points.
    #[must_use]
    pub fn tiny() -> Self {
        ModelConfig {
            k: 8,
            gat_dim: 16,
            cart_mlp: vec![16, 32],
            fuse_hidden: vec![64],
            latent: 64,
            coarse: 32,
            coarse_fc: vec![64, 64],
            coarse_k: 4,
            gcn_dim: 16,
            c_map: vec![16, 16],
            g_map: vec![32, 16],
            phi1: vec![32, 32],
            phi2_hidden: vec![16],
            phi_sigma_hidden: vec![32, 16],
            grid_size: 2,
            grid_side: 0.1,
            refine_hidden: vec![32, 32],
            folding_hidden: vec![32, 32],
            ..ModelConfig::paper()
        }
    }

    /// A preset by name: one of [`PRESETS`].
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an unknown name.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            "bottle" => Ok(Self::bottle()),
            "cpu" => Ok(Self::cpu()),
            "small" => Ok(Self::small()),
            "tiny" => Ok(Self::tiny()),
            "pcn" => Ok(Self::pcn()),
            _ => Err(Error::invalid(
                "preset",
                format!("{name:?}: expected one of {}", PRESETS.join(", ")),
            )),
        }
    }

    /// The grid as [`GridConfig`].
    #[must_use]
    pub fn grid(&self) -> GridConfig {
        GridConfig {
            size: self.grid_size,
            side: self.grid_side,
        }
    }

    /// `M·g²`, the number of fine points.
    #[must_use]
    pub fn fine_points(&self) -> i64 {
        self.coarse * (self.grid_size * self.grid_size) as i64
    }

    /// The fewest points an input cloud may have: `k + 1` for the GAT encoder (a point and its
    /// `k` neighbours), 1 for PointNet.
    #[must_use]
    pub fn min_points(&self) -> i64 {
        match self.encoder {
            EncoderKind::Gat => self.k as i64 + 1,
            EncoderKind::PointNet => 1,
        }
    }

    /// Checks every size: k ≥ 1, at least one GAT layer, positive widths, non-empty feature
    /// MLPs, `coarse ≥ coarse_k + 1`, a valid grid, a slope in `[0, 1]`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::invalid("k", "need at least 1 neighbour"));
        }
        if self.encoder == EncoderKind::Gat && self.gat_layers == 0 {
            return Err(Error::invalid("gat_layers", "need at least 1 GAT layer"));
        }
        if self.coarse_k == 0 {
            return Err(Error::invalid("coarse_k", "need at least 1 neighbour"));
        }
        if self.coarse < self.coarse_k as i64 + 1 {
            return Err(Error::invalid(
                "coarse",
                format!(
                    "{} coarse points cannot each have {} neighbours",
                    self.coarse, self.coarse_k
                ),
            ));
        }
        let lists: [(&'static str, &[i64], bool); 10] = [
            ("cart_mlp", &self.cart_mlp, true),
            ("fuse_hidden", &self.fuse_hidden, false),
            ("coarse_fc", &self.coarse_fc, false),
            ("c_map", &self.c_map, true),
            ("g_map", &self.g_map, true),
            ("phi1", &self.phi1, true),
            ("phi2_hidden", &self.phi2_hidden, false),
            ("phi_sigma_hidden", &self.phi_sigma_hidden, false),
            ("refine_hidden", &self.refine_hidden, false),
            ("folding_hidden", &self.folding_hidden, false),
        ];
        for (name, widths, nonempty) in lists {
            if nonempty && widths.is_empty() {
                return Err(Error::invalid(name, "needs at least one layer"));
            }
            if let Some(w) = widths.iter().find(|&&w| w < 1) {
                return Err(Error::invalid(name, format!("width {w} is not positive")));
            }
        }
        for (name, w) in [
            ("gat_dim", self.gat_dim),
            ("latent", self.latent),
            ("coarse", self.coarse),
            ("gcn_dim", self.gcn_dim),
        ] {
            if w < 1 {
                return Err(Error::invalid(name, format!("{w} is not positive")));
            }
        }
        self.grid().validate()?;
        if !(0.0..=1.0).contains(&self.negative_slope) {
            return Err(Error::invalid(
                "negative_slope",
                format!("{}: expected a value in [0, 1]", self.negative_slope),
            ));
        }
        Ok(())
    }
}
