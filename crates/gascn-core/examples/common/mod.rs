//! What the profiling and benchmark examples share: their flag parsing and the loader
//! settings of a training step (the trainer's, with a fixed seed).

use gascn_core::data::{Augment, FrameMode, LoaderConfig, ViewChoice};
use gascn_core::model::{load_checkpoint, Gascn, ModelConfig, WeightInit};
use tch::{nn::VarStore, Device};

/// The network to time: a checkpoint's own (`weights` not empty: its config, whatever
/// `preset` says — the bundled model's coarse FC is wider than the `cpu` preset's, and the
/// twin takes the checkpoint's config too), else `preset` from initialisation.
pub fn network(preset: &str, weights: &str) -> gascn_core::Result<(VarStore, ModelConfig, Gascn)> {
    if weights.is_empty() {
        let cfg = ModelConfig::preset(preset)?;
        let vs = VarStore::new(Device::Cpu);
        let model = Gascn::new(&vs.root(), &cfg, WeightInit::default())?;
        Ok((vs, cfg, model))
    } else {
        load_checkpoint(weights, Device::Cpu)
    }
}

/// The value after `name` in `args`, parsed, or `default` when absent or unparsable.
pub fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Batches as the trainer draws them: shuffled (seed 0), a random view, the partial's frame,
/// 2,048-point partials, whole batches only.
pub fn train_loader(
    batch: usize,
    augment: Augment,
    complete_points: Option<usize>,
) -> LoaderConfig {
    LoaderConfig {
        batch_size: batch,
        shuffle: true,
        seed: 0,
        views: ViewChoice::Random,
        frame: FrameMode::Partial,
        up: None,
        augment,
        partial_points: Some(2048),
        complete_points,
        drop_last: true,
        repeat: std::collections::BTreeMap::new(),
    }
}
