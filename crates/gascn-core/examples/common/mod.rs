//! What the profiling and benchmark examples share: their flag parsing and the loader
//! settings of a training step (the trainer's, with a fixed seed).

use gascn_core::data::{Augment, FrameMode, LoaderConfig, ViewChoice};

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
