//! Streaming batches out of a [`Dataset`]: shuffling, view choice, normalisation,
//! augmentation and resampling, one batch in memory at a time.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::cloud::Point3;
use crate::error::{Error, Result};
use crate::seed::mix;

use super::frame::{FrameMode, Normalization, UpAxis};
use super::reader::Dataset;

/// Which partial view of each object a pass uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ViewChoice {
    /// One view per object, drawn anew each epoch (PCN's training protocol).
    #[default]
    Random,
    /// Every view of every object (evaluation over all views).
    All,
    /// View `n` of every object (PCN's test split has only `00`).
    Fixed(usize),
}

/// Random changes applied to each training sample, in the normalized frame, identically to
/// its partial and complete clouds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Augment {
    /// Rotate by a uniform random angle about the up axis.
    pub rotate_up: bool,
    /// Scale by a factor uniform in `[1 − s, 1 + s]` (0 = off). Applied after normalisation,
    /// so it changes what the network sees even in [`FrameMode::Partial`].
    pub scale_jitter: f32,
}

impl Augment {
    /// No augmentation (evaluation).
    pub const NONE: Augment = Augment {
        rotate_up: false,
        scale_jitter: 0.0,
    };

    /// The training default: rotation about up and ±5 % scale.
    pub const TRAIN: Augment = Augment {
        rotate_up: true,
        scale_jitter: 0.05,
    };
}

/// How [`Loader`] turns a split into batches.
#[derive(Debug, Clone, PartialEq)]
pub struct LoaderConfig {
    /// Samples per batch (≥ 1).
    pub batch_size: usize,
    /// Shuffle the order each epoch (seeded by `seed` and the epoch).
    pub shuffle: bool,
    /// Seed of every random choice (order, views, augmentation, resampling).
    pub seed: u64,
    /// Which view of each object.
    pub views: ViewChoice,
    /// The frame; see [`FrameMode`].
    pub frame: FrameMode,
    /// The up axis for rotation augmentation; `None` = the dataset's ([`Dataset::up`]).
    pub up: Option<UpAxis>,
    /// Augmentation.
    pub augment: Augment,
    /// Resample every partial to exactly this many points (drop at random, or repeat random
    /// points when short), so a batch stacks into `[B, N, 3]`; `None` keeps each size.
    pub partial_points: Option<usize>,
    /// The same for complete clouds; `None` keeps the file's size.
    pub complete_points: Option<usize>,
    /// Drop a last batch smaller than `batch_size`.
    pub drop_last: bool,
    /// With [`ViewChoice::Random`]: each object of these categories (folder names, the
    /// taxonomy ids) is seen this many times an epoch, each time in another of its views while
    /// it has unused ones. Empty (the default): every object once.
    ///
    /// Why: real scanned meshes are few beside procedural ones (33 against 2,400 in the default
    /// model's data), so one view each per epoch shows the network a real object in about one
    /// sample of 80; they have many views to spare.
    pub repeat: BTreeMap<String, usize>,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        LoaderConfig {
            batch_size: 32,
            shuffle: true,
            seed: 0,
            views: ViewChoice::Random,
            frame: FrameMode::Partial,
            up: None,
            augment: Augment::NONE,
            partial_points: None,
            complete_points: None,
            drop_last: false,
            repeat: BTreeMap::new(),
        }
    }
}

/// One sample ready for the network, in the normalized frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Index of the object in its [`Dataset`].
    pub object: usize,
    /// Category folder name.
    pub category: String,
    /// Model name.
    pub model: String,
    /// View index.
    pub view: usize,
    /// The partial cloud, `[N, 3]`, normalized (and augmented).
    pub partial: Vec<Point3>,
    /// The ground truth, `[M, 3]`, in the same frame as `partial`.
    pub complete: Vec<Point3>,
    /// The map from the file's frame into this sample's frame (augmentation not included:
    /// it is a training-time perturbation, not part of the frame).
    pub normalization: Normalization,
}

/// A batch of samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    /// The samples, in loader order.
    pub samples: Vec<Sample>,
}

impl Batch {
    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the batch is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The partials stacked as a flat row-major `[B, N, 3]` buffer and `N`.
    ///
    /// # Errors
    /// [`Error::Shape`] when partials differ in size (set [`LoaderConfig::partial_points`]).
    pub fn stacked_partials(&self) -> Result<(Vec<f32>, usize)> {
        stack(self.samples.iter().map(|s| &s.partial[..]), "partial")
    }

    /// The complete clouds stacked as `[B, M, 3]` and `M`.
    ///
    /// # Errors
    /// [`Error::Shape`] when they differ in size.
    pub fn stacked_completes(&self) -> Result<(Vec<f32>, usize)> {
        stack(self.samples.iter().map(|s| &s.complete[..]), "complete")
    }
}

fn stack<'a>(
    clouds: impl Iterator<Item = &'a [Point3]> + Clone,
    name: &'static str,
) -> Result<(Vec<f32>, usize)> {
    let n = clouds.clone().next().map_or(0, <[Point3]>::len);
    let mut out = Vec::new();
    for c in clouds {
        if c.len() != n {
            return Err(Error::Shape {
                name,
                expected: format!("[B, {n}, 3] (every cloud the same size)"),
                got: format!("a cloud of {} points", c.len()),
            });
        }
        out.extend(c.iter().flatten());
    }
    Ok((out, n))
}

/// An epoch's batches over a dataset, read lazily.
///
/// Only the batch being returned is in memory; its files are read in parallel (rayon).
/// The same `(config, epoch)` always gives the same batches.
///
/// ```no_run
/// use gascn_core::data::{Dataset, Loader, LoaderConfig, Split};
///
/// let ds = Dataset::open("my-dataset", Split::Train)?;
/// let config = LoaderConfig { batch_size: 8, partial_points: Some(2048), ..Default::default() };
/// for batch in Loader::new(&ds, config)?.epoch(0) {
///     let (flat, n) = batch?.stacked_partials()?; // [8, 2048, 3]
///     assert_eq!(n, 2048);
/// }
/// # Ok::<(), gascn_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Loader<'a> {
    dataset: &'a Dataset,
    config: LoaderConfig,
}

impl<'a> Loader<'a> {
    /// A loader over `dataset`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a batch size or a resample size of 0, a scale jitter
    /// outside `[0, 1)`, or a `repeat` of 0 or of a category the split does not have.
    pub fn new(dataset: &'a Dataset, config: LoaderConfig) -> Result<Loader<'a>> {
        if config.batch_size == 0 {
            return Err(Error::invalid("batch_size", "must be at least 1"));
        }
        for (name, &times) in &config.repeat {
            if times == 0 {
                return Err(Error::invalid(
                    "repeat",
                    format!("{name}: the count must be at least 1"),
                ));
            }
            if !dataset.categories().iter().any(|c| &c.taxonomy_id == name) {
                let known: Vec<&str> = dataset
                    .categories()
                    .iter()
                    .map(|c| c.taxonomy_id.as_str())
                    .collect();
                return Err(Error::invalid(
                    "repeat",
                    format!(
                        "the dataset has no category {name:?} (it has {})",
                        known.join(", ")
                    ),
                ));
            }
        }
        if config.partial_points == Some(0) || config.complete_points == Some(0) {
            return Err(Error::invalid(
                "points",
                "a resample size must be at least 1",
            ));
        }
        let s = config.augment.scale_jitter;
        if !(0.0..1.0).contains(&s) {
            return Err(Error::invalid(
                "scale_jitter",
                format!("{s} is outside [0, 1)"),
            ));
        }
        Ok(Loader { dataset, config })
    }

    /// The `(object, view)` pairs of an epoch, in order.
    #[must_use]
    pub fn order(&self, epoch: u64) -> Vec<(usize, usize)> {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(self.config.seed, epoch, u64::MAX));
        let objects = self.dataset.objects();
        let mut pairs: Vec<(usize, usize)> = match self.config.views {
            ViewChoice::Random => {
                let times: Vec<usize> = self
                    .dataset
                    .categories()
                    .iter()
                    .map(|c| self.config.repeat.get(&c.taxonomy_id).copied().unwrap_or(1))
                    .collect();
                let mut pairs = Vec::with_capacity(objects.len());
                for (i, o) in objects.iter().enumerate() {
                    // Distinct views while they last: draws without replacement from 0..views,
                    // refilled for every further round. Seen once, an object takes exactly
                    // the one draw it always did, so runs without `repeat` are unchanged.
                    let mut pool: Vec<usize> = Vec::new();
                    for _ in 0..times[o.category] {
                        if pool.is_empty() {
                            pool = (0..o.views.max(1)).collect();
                        }
                        let k = rng.random_range(0..pool.len());
                        pairs.push((i, pool.swap_remove(k)));
                    }
                }
                pairs
            }
            ViewChoice::All => objects
                .iter()
                .enumerate()
                .flat_map(|(i, o)| (0..o.views.max(1)).map(move |v| (i, v)))
                .collect(),
            ViewChoice::Fixed(v) => (0..objects.len()).map(|i| (i, v)).collect(),
        };
        if self.config.shuffle {
            for i in (1..pairs.len()).rev() {
                pairs.swap(i, rng.random_range(0..=i));
            }
        }
        pairs
    }

    /// Number of batches per epoch.
    #[must_use]
    pub fn batches_per_epoch(&self) -> usize {
        let n = self.order(0).len();
        let b = self.config.batch_size;
        if self.config.drop_last {
            n / b
        } else {
            n.div_ceil(b)
        }
    }

    /// The batches of epoch `epoch`.
    #[must_use]
    pub fn epoch(&self, epoch: u64) -> Batches<'a> {
        let order = self.order(epoch);
        Batches {
            dataset: self.dataset,
            config: self.config.clone(),
            epoch,
            order,
            next: 0,
        }
    }

    /// Loads one `(object, view)` pair as a sample with this loader's frame, augmentation and
    /// resampling; `salt` seeds the randomness (the position in the epoch for [`Batches`]).
    ///
    /// # Errors
    /// As [`Dataset::load`], and [`Normalization::from_partial`] for an unusable partial.
    pub fn sample(&self, object: usize, view: usize, epoch: u64, salt: u64) -> Result<Sample> {
        make_sample(self.dataset, &self.config, object, view, epoch, salt)
    }
}

/// Iterator over one epoch's batches; see [`Loader::epoch`].
#[derive(Debug)]
pub struct Batches<'a> {
    dataset: &'a Dataset,
    config: LoaderConfig,
    epoch: u64,
    order: Vec<(usize, usize)>,
    next: usize,
}

impl Iterator for Batches<'_> {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Result<Batch>> {
        let b = self.config.batch_size;
        let start = self.next;
        let end = (start + b).min(self.order.len());
        if start >= end || (self.config.drop_last && end - start < b) {
            return None;
        }
        self.next = end;
        let samples: Result<Vec<Sample>> = (start..end)
            .into_par_iter()
            .map(|pos| {
                let (obj, view) = self.order[pos];
                make_sample(
                    self.dataset,
                    &self.config,
                    obj,
                    view,
                    self.epoch,
                    pos as u64,
                )
            })
            .collect();
        Some(samples.map(|samples| Batch { samples }))
    }
}

fn make_sample(
    ds: &Dataset,
    config: &LoaderConfig,
    object: usize,
    view: usize,
    epoch: u64,
    salt: u64,
) -> Result<Sample> {
    let raw = ds.load(object, view)?;
    let mut partial = raw.partial.points;
    let mut complete = raw.complete.points;
    let normalization = config.frame.normalization(&partial).map_err(|e| match e {
        Error::InvalidArgument { problem, .. } => Error::invalid(
            "partial",
            format!("{}/{} view {view}: {problem}", raw.category, raw.model),
        ),
        other => other,
    })?;
    normalization.apply_all(&mut partial);
    normalization.apply_all(&mut complete);

    let mut rng = ChaCha8Rng::seed_from_u64(mix(config.seed, epoch, salt));
    let aug = config.augment;
    if aug.rotate_up {
        let up = config.up.unwrap_or_else(|| ds.up());
        let angle = rng.random_range(0.0..std::f32::consts::TAU);
        for p in partial.iter_mut().chain(complete.iter_mut()) {
            *p = up.rotate(*p, angle);
        }
    }
    if aug.scale_jitter > 0.0 {
        let s = 1.0 + rng.random_range(-aug.scale_jitter..aug.scale_jitter);
        for p in partial.iter_mut().chain(complete.iter_mut()) {
            *p = p.map(|c| c * s);
        }
    }
    if let Some(n) = config.partial_points {
        partial = resample(&partial, n, &mut rng);
    }
    if let Some(n) = config.complete_points {
        complete = resample(&complete, n, &mut rng);
    }
    Ok(Sample {
        object,
        category: raw.category,
        model: raw.model,
        view,
        partial,
        complete,
        normalization,
    })
}

/// Exactly `n` points of `points`: a random subset without replacement when there are more,
/// all of them plus random repeats when there are fewer (repeats rather than zero padding, so
/// no fake point at the origin enters the graph). Order is random either way.
///
/// # Panics
/// Never for `n > 0`; returns an empty vector for empty `points`.
pub fn resample<T: Copy>(points: &[T], n: usize, rng: &mut ChaCha8Rng) -> Vec<T> {
    if points.is_empty() {
        return Vec::new();
    }
    let mut idx: Vec<usize> = (0..points.len()).collect();
    if points.len() >= n {
        // Partial Fisher–Yates: the first n slots become a uniform random subset.
        for i in 0..n {
            let j = rng.random_range(i..idx.len());
            idx.swap(i, j);
        }
        idx.truncate(n);
    } else {
        while idx.len() < n {
            idx.push(rng.random_range(0..points.len()));
        }
        for i in (1..idx.len()).rev() {
            idx.swap(i, rng.random_range(0..=i));
        }
    }
    idx.into_iter().map(|i| points[i]).collect()
}
