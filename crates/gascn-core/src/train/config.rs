//! [`TrainConfig`]: everything a training run needs besides the data and the run folder.
//! Serialised to `RUN_DIR/config.json` so a run can be resumed from its folder alone.

use std::collections::BTreeMap;

use crate::error::{Error, Result};
use crate::model::{ModelConfig, Precision};
use serde::{Deserialize, Serialize};

use super::loss::LossConfig;

/// The network to train: a preset name ([`ModelConfig::preset`]) or a full configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ModelSpec {
    /// A preset by name (`paper`, `bottle`, `pcn`, `small`, `tiny`).
    Preset(String),
    /// Every size spelled out.
    Config(Box<ModelConfig>),
}

impl ModelSpec {
    /// The configuration this names.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an unknown preset or an invalid configuration.
    pub fn resolve(&self) -> Result<ModelConfig> {
        let cfg = match self {
            ModelSpec::Preset(name) => ModelConfig::preset(name)?,
            ModelSpec::Config(cfg) => (**cfg).clone(),
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Step decay of the learning rate: `lr · gamma^⌊epoch / every⌋`.
///
/// The paper only says "a decaying learning rate initialised at 1e-4"; the default follows
/// PCN and GRNet: ×0.7 every 40 epochs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LrDecay {
    /// Multiplier applied at each decay (in `(0, 1]`; 1 = constant rate).
    pub gamma: f64,
    /// Epochs between decays (≥ 1).
    pub every: u64,
}

impl std::str::FromStr for LrDecay {
    type Err = Error;

    /// `GAMMA:EVERY`, e.g. `0.7:40` (PCN's) or `1:1` (constant).
    fn from_str(spec: &str) -> Result<Self> {
        let bad = || {
            Error::invalid(
                "lr_decay",
                format!("{spec:?}: expected GAMMA:EVERY, e.g. 0.7:40 (×0.7 every 40 epochs)"),
            )
        };
        let (g, e) = spec.split_once(':').ok_or_else(bad)?;
        let decay = LrDecay {
            gamma: g.trim().parse().map_err(|_| bad())?,
            every: e.trim().parse().map_err(|_| bad())?,
        };
        if !(decay.gamma > 0.0 && decay.gamma <= 1.0) || decay.every == 0 {
            return Err(bad());
        }
        Ok(decay)
    }
}

impl Default for LrDecay {
    fn default() -> Self {
        LrDecay {
            gamma: 0.7,
            every: 40,
        }
    }
}

/// Everything about a training run except the dataset and the run folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The network (default the `small` preset).
    #[serde(default = "default_model")]
    pub model: ModelSpec,
    /// The loss (default L1 Chamfer with PCN's α schedule).
    #[serde(default)]
    pub loss: LossConfig,
    /// Total epochs of the run (an epoch = one random view of every training object).
    pub epochs: u64,
    /// Samples per optimiser step (default 32, the paper's).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Initial learning rate of Adam (default 1e-4, the paper's).
    #[serde(default = "default_lr")]
    pub lr: f64,
    /// Learning-rate decay (default ×0.7 every 40 epochs).
    #[serde(default)]
    pub lr_decay: LrDecay,
    /// Linear learning-rate warm-up over the run's first this many steps (default 0: none).
    /// For warm starts: Adam's first steps from zeroed moments move every weight by about
    /// the learning rate whatever its gradient, which knocks a trained model back (measured:
    /// validation CD-L1 ×1e3 41.7 → 48.0 after one epoch at 5e-4 without warm-up).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lr_warmup: u64,
    /// Adam's β₁ (default 0.9).
    #[serde(default = "default_beta1")]
    pub beta1: f64,
    /// Adam's β₂ (default 0.999).
    #[serde(default = "default_beta2")]
    pub beta2: f64,
    /// Adam's ε (default 1e-8).
    #[serde(default = "default_eps")]
    pub eps: f64,
    /// Seed of the weight initialisation and of every data choice (order, views,
    /// augmentation, resampling). Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Every partial is resampled to this many points so a batch stacks (default 2048).
    #[serde(default = "default_partial")]
    pub partial_points: usize,
    /// Complete clouds are resampled to this many points for the loss; `None` (default)
    /// keeps the file's size (all complete clouds of a dataset have the same size).
    #[serde(default)]
    pub complete_points: Option<usize>,
    /// Apply the training augmentation (rotation about up, ±5 % scale). Default true.
    #[serde(default = "default_true")]
    pub augment: bool,
    /// Evaluate on the validation split every this many epochs (0 = never). Default 1.
    #[serde(default = "default_eval_every")]
    pub eval_every: u64,
    /// Evaluate on at most this many validation objects (view 0 of each), so evaluation
    /// stays cheap; `None` = all. Default 200.
    #[serde(default = "default_val_limit")]
    pub val_limit: Option<usize>,
    /// Device: `auto`, `cpu`, `cuda`, `cuda:N` (default `auto`).
    #[serde(default = "default_device")]
    pub device: String,
    /// libtorch intra-op threads; `None` (default) keeps libtorch's choice. Resume runs
    /// reproduce an uninterrupted run bit for bit only with the same device and threads.
    #[serde(default)]
    pub threads: Option<usize>,
    /// Arithmetic of the network's Linear layers in training and validation (default fp32;
    /// bf16 keeps fp32 weights, optimiser state and loss, see [`crate::model::precision`]).
    #[serde(default)]
    pub precision: Precision,
    /// Warm start: the run's first weights come from this checkpoint, the optimiser state
    /// starts at zero. The checkpoint holds the same network, or one whose hidden widths are
    /// narrower: it is then embedded so the wider network starts from the same function
    /// ([`crate::model::widen`]). `None` (default): seeded random initialisation.
    /// This is how a model is trained on across sessions with new data or a new recipe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<std::path::PathBuf>,
    /// Keep an exponential moving average of the weights with this decay per step (e.g.
    /// 0.999, about the last 1,000 steps) and validate and keep as `best.safetensors` the
    /// averaged weights ([`super::average`]); `None` (default): the training weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema: Option<f64>,
    /// Each epoch, every training object of these categories (folder names) is seen this many
    /// times, in distinct views while it has them ([`crate::data::LoaderConfig::repeat`]);
    /// empty (default): every object once. Epochs grow by the extra samples.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub repeat: BTreeMap<String, usize>,
}

#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_zero(n: &u64) -> bool {
    *n == 0
}
fn default_model() -> ModelSpec {
    ModelSpec::Preset("small".into())
}
fn default_batch() -> usize {
    32
}
fn default_lr() -> f64 {
    1e-4
}
fn default_beta1() -> f64 {
    0.9
}
fn default_beta2() -> f64 {
    0.999
}
fn default_eps() -> f64 {
    1e-8
}
fn default_partial() -> usize {
    2048
}
fn default_true() -> bool {
    true
}
fn default_eval_every() -> u64 {
    1
}
#[allow(clippy::unnecessary_wraps)]
fn default_val_limit() -> Option<usize> {
    Some(200)
}
fn default_device() -> String {
    "auto".into()
}

impl Default for TrainConfig {
    /// The `small` preset for 100 epochs with the paper's batch size and learning rate.
    fn default() -> Self {
        TrainConfig {
            model: default_model(),
            loss: LossConfig::default(),
            epochs: 100,
            batch_size: default_batch(),
            lr: default_lr(),
            lr_decay: LrDecay::default(),
            lr_warmup: 0,
            beta1: default_beta1(),
            beta2: default_beta2(),
            eps: default_eps(),
            seed: 0,
            partial_points: default_partial(),
            complete_points: None,
            augment: true,
            eval_every: default_eval_every(),
            val_limit: default_val_limit(),
            device: default_device(),
            threads: None,
            precision: Precision::Fp32,
            init: None,
            ema: None,
            repeat: BTreeMap::new(),
        }
    }
}

impl TrainConfig {
    /// The learning rate during epoch `epoch` (0-based).
    #[must_use]
    pub fn lr_at(&self, epoch: u64) -> f64 {
        let n = epoch / self.lr_decay.every.max(1);
        self.lr
            * self
                .lr_decay
                .gamma
                .powi(i32::try_from(n).unwrap_or(i32::MAX))
    }

    /// The learning rate of step `step` (1-based) in epoch `epoch` (0-based): [`Self::lr_at`]
    /// scaled by the warm-up, `min(1, step / lr_warmup)`.
    #[must_use]
    pub fn lr_at_step(&self, epoch: u64, step: u64) -> f64 {
        let lr = self.lr_at(epoch);
        if self.lr_warmup == 0 || step >= self.lr_warmup {
            lr
        } else {
            lr * step as f64 / self.lr_warmup as f64
        }
    }

    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        self.model.resolve()?;
        self.loss.validate()?;
        if self.batch_size == 0 {
            return Err(Error::invalid("batch_size", "must be at least 1"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(Error::invalid("lr", format!("{} is not positive", self.lr)));
        }
        let g = self.lr_decay.gamma;
        if !(g > 0.0 && g <= 1.0) || self.lr_decay.every == 0 {
            return Err(Error::invalid(
                "lr_decay",
                "gamma must be in (0, 1] and every at least 1",
            ));
        }
        if !(0.0..1.0).contains(&self.beta1) || !(0.0..1.0).contains(&self.beta2) {
            return Err(Error::invalid("beta", "β₁ and β₂ must be in [0, 1)"));
        }
        if self.eps.is_nan() || self.eps <= 0.0 {
            return Err(Error::invalid("eps", "must be positive"));
        }
        if self.partial_points == 0 {
            return Err(Error::invalid("partial_points", "must be at least 1"));
        }
        if self.complete_points == Some(0) {
            return Err(Error::invalid("complete_points", "must be at least 1"));
        }
        if self.threads == Some(0) {
            return Err(Error::invalid("threads", "must be at least 1"));
        }
        if let Some(d) = self.ema {
            super::average::check_decay(d)?;
        }
        crate::device::parse_device(&self.device)?;
        Ok(())
    }
}
