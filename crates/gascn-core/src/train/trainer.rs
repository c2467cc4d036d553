//! The training loop: Adam over the network's variables, a JSONL log, validation, and
//! checkpoints from which a run resumes exactly where it stopped.
//!
//! # The run folder
//! - `config.json` — [`RunFile`]: the dataset folder and the [`TrainConfig`].
//! - `log.jsonl` — one JSON object per line, flushed per line: a [`StepRecord`] per optimiser
//!   step (`"kind": "step"`) and an [`EvalRecord`] per validation (`"kind": "eval"`). Epochs
//!   in the log are 1-based (the epoch in progress, or just completed for an eval line);
//!   steps count optimiser steps from 1.
//! - `last.safetensors` — the weights after the last completed epoch (or at a stop), with the
//!   [`TrainState`] as JSON in its metadata under [`STATE_KEY`].
//! - `optim-<step>.safetensors` — Adam's first and second moments (`m.<var>`, `v.<var>`)
//!   at that step; `last.safetensors` names its file, older ones are deleted.
//! - `best.safetensors` — the weights with the lowest validation CD-L1 so far: with
//!   `TrainConfig::ema`, the averaged weights ([`super::average`]), which the optimiser file
//!   also holds (`ema.<var>`) so a resumed run continues the same average.
//!
//! Every file is written to a temporary name and renamed, so a crash leaves the previous
//! version (and the temporary file, which the next resume removes). The optimiser file is
//! written before `last.safetensors` refers to it, so the two always match.
//!
//! # Exact resume
//! Adam is implemented here (tch's optimiser hides its moments), the data order,
//! views, augmentation and resampling are pure functions of (seed, epoch, position), and the
//! network has no run-time randomness, so a resumed run computes the same steps as an
//! uninterrupted one: on the same device with the same thread count the weights are bit for
//! bit the same. On resume the log is cut back to the checkpoint's step.

use std::collections::BTreeMap;
use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use super::log::{EvalRecord, StepRecord};
use crate::chamfer;
use crate::cloud::Point3;
use crate::data::{Augment, Batch, Dataset, FrameMode, Loader, LoaderConfig, Split, ViewChoice};
use crate::error::{Error, Result};
use crate::io::{remove_stale_temps, write_atomic};
use crate::model::checkpoint::{read_metadata, write_tensors};
use crate::model::widen::widened;
use crate::model::{load_checkpoint, save_checkpoint, Gascn, ModelConfig, WeightInit};

use super::adam::{adam_step, zero_moments, AdamConfig};
use super::average::WeightAverage;
use super::config::TrainConfig;
use super::loss::completion_loss;

/// `RUN_DIR/config.json`.
pub const CONFIG_FILE: &str = "config.json";
/// `RUN_DIR/log.jsonl`.
pub const LOG_FILE: &str = "log.jsonl";
/// `RUN_DIR/last.safetensors`.
pub const LAST_FILE: &str = "last.safetensors";
/// `RUN_DIR/best.safetensors`.
pub const BEST_FILE: &str = "best.safetensors";
/// Metadata key of the [`TrainState`] JSON in `last.safetensors`.
pub const STATE_KEY: &str = "train.state";
/// F-score threshold of the validation metrics, in the normalized frame.
pub const EVAL_TAU: f64 = 0.01;

/// What `config.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunFile {
    /// The dataset folder.
    pub data: PathBuf,
    /// The training configuration.
    pub train: TrainConfig,
}

/// Where a run stands; stored with every `last.safetensors`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrainState {
    /// Completed epochs (0-based index of the epoch in progress).
    pub epoch: u64,
    /// Batches of epoch `epoch` already done (non-zero only after a stop mid-epoch).
    pub batch: usize,
    /// Optimiser steps done.
    pub step: u64,
    /// Lowest validation CD-L1 so far.
    pub best_cd_l1: Option<f64>,
    /// The (1-based) epoch that reached it.
    pub best_epoch: Option<u64>,
    /// The seed of the run (weights and data).
    pub seed: u64,
    /// The optimiser file (in the run folder) holding Adam's moments at `step`.
    pub optimizer: String,
    /// Training time so far, over every session, seconds.
    pub elapsed_s: f64,
}

#[derive(Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum LogLine<'a> {
    Step(&'a StepRecord),
    Eval(&'a EvalRecord),
}

/// What [`Trainer::run`] reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// The loop starts: the total and already-done steps, for a progress bar.
    Started {
        /// Steps of the whole run.
        total_steps: u64,
        /// Steps already done (resume).
        done_steps: u64,
        /// Batches per epoch.
        batches_per_epoch: usize,
    },
    /// A step finished.
    Step(StepRecord),
    /// A validation finished.
    Eval(EvalRecord),
    /// `last.safetensors` was written after this many completed epochs.
    Checkpoint {
        /// Completed epochs.
        epoch: u64,
        /// Steps done.
        step: u64,
    },
}

/// The outcome of [`Trainer::run`].
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Completed epochs.
    pub epochs: u64,
    /// Steps done.
    pub steps: u64,
    /// Whether `stop` ended the run early.
    pub stopped: bool,
    /// The last step's record.
    pub last_step: Option<StepRecord>,
    /// The last validation of this session.
    pub last_eval: Option<EvalRecord>,
    /// Lowest validation CD-L1 of the run.
    pub best_cd_l1: Option<f64>,
    /// Training time over every session, seconds.
    pub elapsed_s: f64,
}

/// A training run bound to its folder. See the [module docs](self).
#[derive(Debug)]
pub struct Trainer {
    run: RunFile,
    run_dir: PathBuf,
    model_cfg: ModelConfig,
    device: Device,
    vs: nn::VarStore,
    model: Gascn,
    params: Vec<(String, Tensor)>,
    moments: Vec<(Tensor, Tensor)>,
    average: Option<WeightAverage>,
    state: TrainState,
    train: Dataset,
    val: Option<Dataset>,
}

fn json_err(path: &Path, e: &serde_json::Error) -> Error {
    Error::format(path, "JSON", e.to_string())
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_vec_pretty(value).map_err(|e| json_err(path, &e))?;
    write_atomic(path, |w| w.write_all(&text).map_err(|e| Error::io(path, e)))
}

/// The variables that take gradients, sorted by name.
fn trainable(vs: &nn::VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .filter(|(_, t)| t.requires_grad())
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// The training split's loader: one random view per object (times `repeat`), shuffled and
/// augmented.
fn train_loader_config(c: &TrainConfig) -> LoaderConfig {
    LoaderConfig {
        batch_size: c.batch_size,
        shuffle: true,
        seed: c.seed,
        views: ViewChoice::Random,
        frame: FrameMode::Partial,
        up: None,
        augment: if c.augment {
            Augment::TRAIN
        } else {
            Augment::NONE
        },
        partial_points: Some(c.partial_points),
        complete_points: c.complete_points,
        drop_last: false,
        repeat: c.repeat.clone(),
    }
}

fn open_splits(data: &Path) -> Result<(Dataset, Option<Dataset>)> {
    let train = Dataset::open(data, Split::Train)?;
    // A dataset without a validation split (no val/ or valid/ folder) trains without
    // evaluation; a validation split that exists but cannot be read is an error, not a run
    // that silently never validates.
    let val = if Split::Val.dir(data).is_dir() {
        Some(Dataset::open(data, Split::Val)?)
    } else {
        None
    };
    Ok((train, val))
}

/// The outcome of a validation pass that a stop may cut short.
enum Validation {
    /// The metrics (`None` without a validation split or samples) and the objects seen.
    Done(Option<(chamfer::Metrics, usize)>),
    /// `stop` was set before the pass finished.
    Stopped,
}

/// The trainer's [`crate::test_hook`] points: while held, the thread keeps working in
/// libtorch, as a long phase of a real step would.
fn stall(point: impl FnOnce() -> String, stop: &AtomicBool) -> Result<()> {
    crate::test_hook::stall(point, Some(stop), || -> Result<()> {
        let a = Tensor::f_ones([64, 64], (Kind::Float, Device::Cpu))?;
        let _ = a.f_matmul(&a)?;
        Ok(())
    })
}

fn setup_threads(cfg: &TrainConfig) {
    crate::memory::reuse_freed_memory();
    if let Some(n) = cfg.threads {
        tch::set_num_threads(i32::try_from(n).unwrap_or(i32::MAX));
    }
}

impl Trainer {
    /// Starts a new run of `config` on the dataset in `data_dir`, in `run_dir` (created; it
    /// must not exist or be empty). Writes `config.json`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an invalid config or a non-empty `run_dir`;
    /// errors of [`Dataset::open`] for the training split; [`Error::Io`]; [`Error::Torch`].
    pub fn new(
        config: TrainConfig,
        data_dir: impl Into<PathBuf>,
        run_dir: impl Into<PathBuf>,
    ) -> Result<Trainer> {
        let data = data_dir.into();
        let run_dir = run_dir.into();
        config.validate()?;
        if run_dir.exists()
            && fs::read_dir(&run_dir)
                .map_err(|e| Error::io(&run_dir, e))?
                .next()
                .is_some()
        {
            return Err(Error::invalid(
                "run_dir",
                format!(
                    "{} exists and is not empty: resume it, or choose a new folder",
                    run_dir.display()
                ),
            ));
        }
        let model_cfg = config.model.resolve()?;
        let device = crate::device::parse_device(&config.device)?;
        let (train, val) = open_splits(&data)?;
        // A bad loader setting (a `repeat` of a category the data lacks) fails here, before
        // the run folder exists.
        Loader::new(&train, train_loader_config(&config))?;
        setup_threads(&config);
        fs::create_dir_all(&run_dir).map_err(|e| Error::io(&run_dir, e))?;
        let (vs, mut model) = match &config.init {
            None => {
                let vs = nn::VarStore::new(device);
                // Not from libtorch's generator: it is one per process (see model::init).
                let model = Gascn::new(&vs.root(), &model_cfg, WeightInit::new(config.seed))?;
                (vs, model)
            }
            Some(init) => {
                let (vs, init_cfg, model) = load_checkpoint(init, device)?;
                if init_cfg == model_cfg {
                    (vs, model)
                } else {
                    // A wider network: the checkpoint's weights embedded so that it starts
                    // computing what the checkpoint does (model::widen checks that).
                    widened(&vs, &model, init, &model_cfg, WeightInit::new(config.seed))?
                }
            }
        };
        model.set_precision(config.precision);
        let params = trainable(&vs);
        let tensors: Vec<Tensor> = params.iter().map(|(_, p)| p.shallow_clone()).collect();
        let moments = zero_moments(&tensors)?;
        let average = config
            .ema
            .map(|d| WeightAverage::new(&tensors, d))
            .transpose()?;
        let state = TrainState {
            seed: config.seed,
            ..TrainState::default()
        };
        let run = RunFile {
            data,
            train: config,
        };
        write_json(&run_dir.join(CONFIG_FILE), &run)?;
        // Start from an empty log.
        write_atomic(&run_dir.join(LOG_FILE), |_| Ok(()))?;
        Ok(Trainer {
            run,
            run_dir,
            model_cfg,
            device,
            vs,
            model,
            params,
            moments,
            average,
            state,
            train,
            val,
        })
    }

    /// Reopens the run in `run_dir` at its `last.safetensors` (weights, Adam's moments, the
    /// position in the data) and cuts `log.jsonl` back to that step. Temporary files that a
    /// killed run left in `run_dir` are removed first (see [`remove_stale_temps`]).
    ///
    /// # Errors
    /// [`Error::Io`] / [`Error::Format`] for a missing or corrupt `config.json`,
    /// `last.safetensors` or optimiser file (a run killed before its first checkpoint has
    /// nothing to resume); errors of [`Dataset::open`].
    pub fn resume(run_dir: impl Into<PathBuf>) -> Result<Trainer> {
        let run_dir = run_dir.into();
        // A run killed in the middle of a write left its temporary file; nothing else writes
        // this folder's files, and remove_stale_temps spares those of a live process.
        remove_stale_temps(&run_dir, |_| true)?;
        let cfg_path = run_dir.join(CONFIG_FILE);
        let bytes = fs::read(&cfg_path).map_err(|e| Error::io(&cfg_path, e))?;
        let run: RunFile = serde_json::from_slice(&bytes).map_err(|e| json_err(&cfg_path, &e))?;
        run.train.validate()?;
        let device = crate::device::parse_device(&run.train.device)?;
        let last = run_dir.join(LAST_FILE);
        let meta = read_metadata(&last)?;
        let state_json = meta
            .get(STATE_KEY)
            .ok_or_else(|| Error::format(&last, "safetensors", format!("no {STATE_KEY}")))?;
        let state: TrainState =
            serde_json::from_str(state_json).map_err(|e| json_err(&last, &e))?;
        let (vs, model_cfg, mut model) = load_checkpoint(&last, device)?;
        model.set_precision(run.train.precision);
        let params = trainable(&vs);
        let optim_path = run_dir.join(&state.optimizer);
        let mut stored: BTreeMap<String, Tensor> = Tensor::read_safetensors(&optim_path)
            .map_err(|e| Error::format(&optim_path, "safetensors", e.to_string()))?
            .into_iter()
            .collect();
        let mut take = |prefix: &str, name: &str, p: &Tensor| -> Result<Tensor> {
            let key = format!("{prefix}.{name}");
            let t = stored.remove(&key).ok_or_else(|| {
                Error::format(&optim_path, "safetensors", format!("{key} is missing"))
            })?;
            if t.size() != p.size() {
                return Err(Error::format(
                    &optim_path,
                    "safetensors",
                    format!("{key}: shape {:?}, expected {:?}", t.size(), p.size()),
                ));
            }
            Ok(t.f_to_kind(Kind::Float)?.f_to(device)?)
        };
        let moments = params
            .iter()
            .map(|(name, p)| Ok((take("m", name, p)?, take("v", name, p)?)))
            .collect::<Result<Vec<_>>>()?;
        let average = match run.train.ema {
            None => None,
            Some(d) => {
                let shadow = params
                    .iter()
                    .map(|(name, p)| take("ema", name, p))
                    .collect::<Result<Vec<_>>>()?;
                let tensors: Vec<Tensor> = params.iter().map(|(_, p)| p.shallow_clone()).collect();
                Some(WeightAverage::from_stored(&tensors, shadow, d)?)
            }
        };
        let (train, val) = open_splits(&run.data)?;
        setup_threads(&run.train);
        truncate_log(&run_dir.join(LOG_FILE), &state)?;
        Ok(Trainer {
            run,
            run_dir,
            model_cfg,
            device,
            vs,
            model,
            params,
            moments,
            average,
            state,
            train,
            val,
        })
    }

    /// Changes the run's total epochs (e.g. to extend a finished run) and rewrites
    /// `config.json`.
    ///
    /// # Errors
    /// [`Error::Io`] when `config.json` cannot be written.
    pub fn set_epochs(&mut self, epochs: u64) -> Result<()> {
        self.run.train.epochs = epochs;
        write_json(&self.run_dir.join(CONFIG_FILE), &self.run)
    }

    /// Changes the libtorch threads the run uses from now on (a machine's setting, not the
    /// recipe's: a run resumed on another machine, or one started at 1 thread beside another
    /// run and continued alone) and rewrites `config.json`. `None`: libtorch's choice.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for 0 threads; [`Error::Io`] when `config.json` cannot be
    /// written.
    pub fn set_threads(&mut self, threads: Option<usize>) -> Result<()> {
        if threads == Some(0) {
            return Err(Error::invalid("threads", "must be at least 1"));
        }
        self.run.train.threads = threads;
        setup_threads(&self.run.train);
        write_json(&self.run_dir.join(CONFIG_FILE), &self.run)
    }

    /// The training configuration.
    #[must_use]
    pub fn config(&self) -> &TrainConfig {
        &self.run.train
    }

    /// The network's configuration.
    #[must_use]
    pub fn model_config(&self) -> &ModelConfig {
        &self.model_cfg
    }

    /// Where the run stands.
    #[must_use]
    pub fn state(&self) -> &TrainState {
        &self.state
    }

    /// The network's variables.
    #[must_use]
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// The device the run trains on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    fn tensor(&self, flat: &[f32], b: usize, n: usize) -> Result<Tensor> {
        Ok(Tensor::f_from_slice(flat)?
            .f_view([b as i64, n as i64, 3])?
            .f_to(self.device)?)
    }

    /// One Adam step with learning rate `lr`; `self.state.step` is the step number (≥ 1).
    fn adam(&mut self, lr: f64) -> Result<()> {
        let c = &self.run.train;
        let cfg = AdamConfig {
            beta1: c.beta1,
            beta2: c.beta2,
            eps: c.eps,
        };
        let params = self.params.iter_mut().map(|(_, p)| p);
        adam_step(params, &mut self.moments, lr, &cfg, self.state.step)
    }

    fn step(&mut self, batch: &Batch, lr: f64, stop: &AtomicBool) -> Result<(f64, f64, f64, f64)> {
        let step = self.state.step + 1;
        let (flat, n) = batch.stacked_partials()?;
        let input = self.tensor(&flat, batch.len(), n)?;
        let (flat, m) = batch.stacked_completes()?;
        let gt = self.tensor(&flat, batch.len(), m)?;
        stall(|| format!("forward@{step}"), stop)?;
        let out = self.model.forward(&input, None)?;
        stall(|| format!("loss@{step}"), stop)?;
        let parts = completion_loss(
            &out.coarse,
            &out.fine,
            &gt,
            &self.run.train.loss,
            self.state.step,
        )?;
        stall(|| format!("backward@{step}"), stop)?;
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
        parts.total.f_backward()?;
        stall(|| format!("optimizer@{step}"), stop)?;
        self.state.step += 1;
        self.adam(lr)?;
        if let Some(avg) = &mut self.average {
            avg.update(self.params.iter().map(|(_, p)| p), self.state.step)?;
        }
        let total = parts.coarse + parts.alpha * parts.fine;
        Ok((total, parts.coarse, parts.fine, parts.alpha))
    }

    /// Validation metrics of the current weights, `None` without a validation split.
    ///
    /// # Errors
    /// Data, model and metric errors.
    pub fn evaluate(&self) -> Result<Option<(chamfer::Metrics, usize)>> {
        match self.validate(&AtomicBool::new(false))? {
            Validation::Done(m) => Ok(m),
            Validation::Stopped => Ok(None),
        }
    }

    /// [`Trainer::evaluate`], abandoned (with nothing to show) when `stop` is set before a
    /// batch: a stop does not wait for a whole validation pass.
    fn validate(&self, stop: &AtomicBool) -> Result<Validation> {
        let Some(val) = &self.val else {
            return Ok(Validation::Done(None));
        };
        let c = &self.run.train;
        let loader = Loader::new(
            val,
            LoaderConfig {
                batch_size: c.batch_size,
                shuffle: false,
                seed: c.seed,
                views: ViewChoice::Fixed(0),
                frame: FrameMode::Partial,
                up: None,
                augment: Augment::NONE,
                partial_points: Some(c.partial_points),
                complete_points: None,
                drop_last: false,
                repeat: std::collections::BTreeMap::new(),
            },
        )?;
        let limit = c.val_limit.unwrap_or(usize::MAX);
        let (mut l1, mut l2, mut f, mut count) = (0.0, 0.0, 0.0, 0usize);
        for batch in loader.epoch(0) {
            if count >= limit {
                break;
            }
            if stop.load(Ordering::SeqCst) {
                return Ok(Validation::Stopped);
            }
            let mut batch = batch?;
            batch.samples.truncate(limit - count);
            let (flat, n) = batch.stacked_partials()?;
            let input = self.tensor(&flat, batch.len(), n)?;
            let fine = tch::no_grad(|| self.model.forward(&input, None))?.fine;
            let nf = fine.size()[1] as usize;
            let fine = fine
                .f_to(Device::Cpu)?
                .f_to_kind(Kind::Float)?
                .f_contiguous()?
                .f_reshape([-1])?;
            let values = Vec::<f32>::try_from(&fine)?;
            for (i, s) in batch.samples.iter().enumerate() {
                let pred: Vec<Point3> = values[i * nf * 3..(i + 1) * nf * 3]
                    .chunks_exact(3)
                    .map(|p| [p[0], p[1], p[2]])
                    .collect();
                let m = chamfer::metrics(&pred, &s.complete, EVAL_TAU)?;
                l1 += m.cd_l1;
                l2 += m.cd_l2;
                f += m.f_score;
                count += 1;
            }
        }
        if count == 0 {
            return Ok(Validation::Done(None));
        }
        let k = count as f64;
        Ok(Validation::Done(Some((
            chamfer::Metrics {
                cd_l1: l1 / k,
                cd_l2: l2 / k,
                f_score: f / k,
                precision: f64::NAN,
                recall: f64::NAN,
                tau: EVAL_TAU,
                n_pred: 0,
                n_gt: 0,
            },
            count,
        ))))
    }

    /// Validates the weights the run keeps as its best: the training weights, or with a
    /// weight average the averaged ones, then (third field) the training weights' CD-L1 too.
    /// `None` when `stop` cut the pass short; the training weights are in place afterwards
    /// either way.
    #[allow(clippy::type_complexity)]
    fn validate_for_best(
        &mut self,
        stop: &AtomicBool,
    ) -> Result<Option<Option<(chamfer::Metrics, usize, Option<f64>)>>> {
        let raw = match self.validate(stop)? {
            Validation::Done(Some(done)) => done,
            Validation::Done(None) => return Ok(Some(None)),
            Validation::Stopped => return Ok(None),
        };
        let Some(averaged) = self.with_averaged_weights(|t| t.validate(stop))? else {
            return Ok(Some(Some((raw.0, raw.1, None))));
        };
        match averaged {
            Validation::Done(Some((m, objects))) => Ok(Some(Some((m, objects, Some(raw.0.cd_l1))))),
            Validation::Done(None) => Ok(Some(None)),
            Validation::Stopped => Ok(None),
        }
    }

    /// `best.safetensors`: the averaged weights with a weight average, else the training
    /// weights.
    fn save_best(&mut self, extra: &BTreeMap<String, String>) -> Result<()> {
        let path = self.run_dir.join(BEST_FILE);
        let save = |t: &mut Trainer| save_checkpoint(&path, &t.vs, &t.model_cfg, extra);
        match self.with_averaged_weights(save)? {
            Some(()) => Ok(()),
            None => save(self),
        }
    }

    /// `f` run with the averaged weights in the network's variables, the training weights
    /// put back afterwards whatever `f` returned; `None` (and `f` not run) without an average.
    fn with_averaged_weights<T>(
        &mut self,
        f: impl FnOnce(&mut Trainer) -> Result<T>,
    ) -> Result<Option<T>> {
        let Some(mut avg) = self.average.take() else {
            return Ok(None);
        };
        avg.swap(self.params.iter_mut().map(|(_, p)| p))?;
        let out = f(self);
        // The training weights go back before anything else can fail or return.
        let back = avg.swap(self.params.iter_mut().map(|(_, p)| p));
        self.average = Some(avg);
        back?;
        out.map(Some)
    }

    /// Writes the optimiser file, then `last.safetensors` naming it, then deletes older
    /// optimiser files.
    fn save_last(&mut self, stop: &AtomicBool) -> Result<()> {
        let step = self.state.step;
        stall(|| format!("checkpoint@{step}"), stop)?;
        let name = format!("optim-{:010}.safetensors", self.state.step);
        let path = self.run_dir.join(&name);
        let mut tensors: Vec<(String, Tensor)> = Vec::with_capacity(2 * self.params.len());
        for ((pname, _), (m, v)) in self.params.iter().zip(&self.moments) {
            tensors.push((format!("m.{pname}"), m.f_to(Device::Cpu)?));
            tensors.push((format!("v.{pname}"), v.f_to(Device::Cpu)?));
        }
        if let Some(avg) = &self.average {
            for ((pname, _), s) in self.params.iter().zip(avg.shadow()) {
                tensors.push((format!("ema.{pname}"), s.f_to(Device::Cpu)?));
            }
        }
        // Through write_atomic like every other file, so a kill in the middle leaves a
        // temporary file that the next resume recognises and removes.
        write_tensors(&path, &tensors, &BTreeMap::new())?;
        self.state.optimizer = name.clone();
        let state = serde_json::to_string(&self.state).map_err(|e| json_err(&path, &e))?;
        let extra = BTreeMap::from([(STATE_KEY.to_string(), state)]);
        save_checkpoint(
            self.run_dir.join(LAST_FILE),
            &self.vs,
            &self.model_cfg,
            &extra,
        )?;
        for entry in fs::read_dir(&self.run_dir).map_err(|e| Error::io(&self.run_dir, e))? {
            let entry = entry.map_err(|e| Error::io(&self.run_dir, e))?;
            let file = entry.file_name().to_string_lossy().into_owned();
            if file.starts_with("optim-") && file.ends_with(".safetensors") && file != name {
                fs::remove_file(entry.path()).map_err(|e| Error::io(entry.path(), e))?;
            }
        }
        Ok(())
    }

    /// Trains until `config.epochs` epochs are done or `stop` is set (checked between steps
    /// and between validation batches: the step in progress finishes, a validation in
    /// progress is abandoned and redone on resume, `last.safetensors` is saved, and the run
    /// returns with [`Summary::stopped`]). Checkpoints after every epoch; validates every
    /// `eval_every` epochs and keeps `best.safetensors`.
    ///
    /// `stop` is only read, on this thread: whatever sets it (a Ctrl-C handler) needs no
    /// libtorch, and nothing here runs libtorch on another thread.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an empty training split; data, model, loss and I/O
    /// errors.
    pub fn run(
        &mut self,
        progress: &mut dyn FnMut(&Progress),
        stop: &AtomicBool,
    ) -> Result<Summary> {
        let epochs = self.run.train.epochs;
        let eval_every = self.run.train.eval_every;
        // The loader borrows the training split; a clone keeps `self` free for the steps.
        let train = self.train.clone();
        let loader = Loader::new(&train, train_loader_config(&self.run.train))?;
        let nb = loader.batches_per_epoch();
        if nb == 0 {
            return Err(Error::invalid("data", "the training split has no samples"));
        }
        progress(&Progress::Started {
            total_steps: epochs * nb as u64,
            done_steps: self.state.step,
            batches_per_epoch: nb,
        });
        let log_path = self.run_dir.join(LOG_FILE);
        let mut log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| Error::io(&log_path, e))?;
        let mut append = |line: &LogLine| -> Result<()> {
            let mut text = serde_json::to_string(line).map_err(|e| json_err(&log_path, &e))?;
            text.push('\n');
            log.write_all(text.as_bytes())
                .and_then(|()| log.flush())
                .map_err(|e| Error::io(&log_path, e))
        };
        let session = Instant::now();
        let base_elapsed = self.state.elapsed_s;
        let elapsed = |s: &Instant| base_elapsed + s.elapsed().as_secs_f64();
        let mut summary = Summary {
            epochs: self.state.epoch,
            steps: self.state.step,
            stopped: false,
            last_step: None,
            last_eval: None,
            best_cd_l1: self.state.best_cd_l1,
            elapsed_s: base_elapsed,
        };
        'epochs: while self.state.epoch < epochs {
            let e = self.state.epoch;
            let skip = self.state.batch;
            let mut batches = loader.epoch(e).skip(skip);
            for i in skip..nb {
                if stop.load(Ordering::SeqCst) {
                    summary.stopped = true;
                    break 'epochs;
                }
                let step = self.state.step + 1;
                stall(|| format!("data@{step}"), stop)?;
                let t0 = Instant::now();
                let Some(batch) = batches.next() else {
                    break;
                };
                let batch = batch?;
                let lr = self.run.train.lr_at_step(e, step);
                let (loss, coarse, fine, alpha) = self.step(&batch, lr, stop)?;
                self.state.batch = i + 1;
                let record = StepRecord {
                    epoch: e + 1,
                    step: self.state.step,
                    loss,
                    coarse: Some(coarse),
                    fine: Some(fine),
                    alpha: Some(alpha),
                    lr: Some(lr),
                    samples_per_s: Some(batch.len() as f64 / t0.elapsed().as_secs_f64().max(1e-9)),
                    elapsed_s: Some(elapsed(&session)),
                };
                append(&LogLine::Step(&record))?;
                progress(&Progress::Step(record.clone()));
                summary.last_step = Some(record);
            }
            if eval_every > 0 && (e + 1).is_multiple_of(eval_every) {
                let step = self.state.step;
                stall(|| format!("validation@{step}"), stop)?;
                let Some(done) = self.validate_for_best(stop)? else {
                    // Saved below as "every batch of epoch e done, not validated", so a
                    // resume validates first.
                    summary.stopped = true;
                    break 'epochs;
                };
                if let Some((m, objects, raw_cd_l1)) = done {
                    let record = EvalRecord {
                        epoch: e + 1,
                        step: self.state.step,
                        split: "val".into(),
                        cd_l1: m.cd_l1,
                        cd_l2: m.cd_l2,
                        f_score: m.f_score,
                        raw_cd_l1,
                        objects: Some(objects),
                        elapsed_s: Some(elapsed(&session)),
                    };
                    append(&LogLine::Eval(&record))?;
                    if self.state.best_cd_l1.is_none_or(|b| m.cd_l1 < b) {
                        self.state.best_cd_l1 = Some(m.cd_l1);
                        self.state.best_epoch = Some(e + 1);
                        let extra = BTreeMap::from([
                            ("train.epoch".to_string(), (e + 1).to_string()),
                            ("train.step".to_string(), self.state.step.to_string()),
                            ("train.cd_l1".to_string(), m.cd_l1.to_string()),
                        ]);
                        self.save_best(&extra)?;
                    }
                    progress(&Progress::Eval(record.clone()));
                    summary.last_eval = Some(record);
                }
            }
            self.state.epoch += 1;
            self.state.batch = 0;
            self.state.elapsed_s = elapsed(&session);
            self.save_last(stop)?;
            progress(&Progress::Checkpoint {
                epoch: self.state.epoch,
                step: self.state.step,
            });
        }
        if summary.stopped {
            self.state.elapsed_s = elapsed(&session);
            self.save_last(stop)?;
        }
        summary.epochs = self.state.epoch;
        summary.steps = self.state.step;
        summary.best_cd_l1 = self.state.best_cd_l1;
        summary.elapsed_s = self.state.elapsed_s.max(elapsed(&session));
        Ok(summary)
    }
}

/// Cuts the log back to the lines of `state`: steps up to `state.step`, evaluations of
/// completed epochs; a torn last line is dropped.
fn truncate_log(path: &Path, state: &TrainState) -> Result<()> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut kept = String::new();
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let step = v["step"].as_u64().unwrap_or(u64::MAX);
        let epoch = v["epoch"].as_u64().unwrap_or(u64::MAX);
        let keep = match v["kind"].as_str() {
            Some("step") => step <= state.step,
            Some("eval") => step <= state.step && epoch <= state.epoch,
            _ => false,
        };
        if keep {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    write_atomic(path, |w| {
        w.write_all(kept.as_bytes()).map_err(|e| Error::io(path, e))
    })
}

#[cfg(test)]
#[path = "trainer_tests.rs"]
mod tests;
