//! `train`: run or resume a training run with a progress bar and Ctrl-C handling;
//! `ablation`: the paper's four variants on the same data and budget, plotted together.

use std::sync::atomic::{AtomicBool, Ordering};

use std::path::Path;

use anyhow::{bail, Context, Result};
use gascn_core::chamfer::{CD_L1_DISPLAY_SCALE, CD_L2_DISPLAY_SCALE};
use gascn_core::model::precision::cpu_has_native_bf16;
use gascn_core::model::{Gascn, ModelConfig, Precision, WeightInit};
use gascn_core::train::{read_log, ModelSpec, Progress, Summary, TrainConfig, Trainer};
use tch::{nn::VarStore, Device};

use super::{AblationArgs, TrainArgs};

/// Set by the Ctrl-C handler (on its own thread, which never calls libtorch); the trainer
/// stops after the current step.
static STOP: AtomicBool = AtomicBool::new(false);

/// The preset by name, or the preset with its encoder/decoder switched (an ablation).
fn model_spec(preset: &str, encoder: Option<&str>, decoder: Option<&str>) -> Result<ModelSpec> {
    if encoder.is_none() && decoder.is_none() {
        return Ok(ModelSpec::Preset(preset.to_string()));
    }
    let mut cfg = ModelConfig::preset(preset)?;
    if let Some(e) = encoder {
        cfg.encoder = e.parse()?;
    }
    if let Some(d) = decoder {
        cfg.decoder = d.parse()?;
    }
    Ok(ModelSpec::Config(Box::new(cfg)))
}

fn new_config(a: &TrainArgs) -> Result<TrainConfig> {
    let d = TrainConfig::default();
    let model = match &a.model_config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading the model configuration {}", path.display()))?;
            let cfg: ModelConfig = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a model configuration", path.display()))?;
            cfg.validate()
                .with_context(|| format!("{}: invalid model configuration", path.display()))?;
            ModelSpec::Config(Box::new(cfg))
        }
        None => model_spec(
            a.preset.as_deref().unwrap_or("small"),
            a.encoder.as_deref(),
            a.decoder.as_deref(),
        )?,
    };
    Ok(TrainConfig {
        model,
        precision: match &a.precision {
            Some(p) => p.parse()?,
            None => d.precision,
        },
        epochs: a.epochs.unwrap_or(d.epochs),
        batch_size: a.batch.unwrap_or(d.batch_size),
        lr: a.lr.unwrap_or(d.lr),
        device: a.device.clone().unwrap_or(d.device.clone()),
        seed: a.seed.unwrap_or(d.seed),
        partial_points: a.partial_points.unwrap_or(d.partial_points),
        complete_points: a.complete_points.or(d.complete_points),
        eval_every: a.eval_every.unwrap_or(d.eval_every),
        val_limit: a.val_limit.or(d.val_limit),
        augment: !a.no_augment,
        threads: a.threads,
        loss: gascn_core::train::LossConfig {
            alpha: match &a.alpha {
                Some(spec) => spec.parse()?,
                None => d.loss.alpha.clone(),
            },
            ..d.loss.clone()
        },
        lr_decay: match &a.lr_decay {
            Some(spec) => spec.parse()?,
            None => d.lr_decay,
        },
        lr_warmup: a.lr_warmup.unwrap_or(d.lr_warmup),
        init: a.init.clone(),
        ema: a.ema,
        repeat: parse_repeat(&a.repeat)?,
        ..d
    })
}

pub(super) fn train(a: &TrainArgs) -> Result<()> {
    let mut trainer = if let Some(run) = &a.resume {
        if let Err(e) = std::fs::metadata(run) {
            return Err(gascn_core::Error::io(run, e)).context("resuming a run");
        }
        if !run.join(gascn_core::train::trainer::LAST_FILE).is_file() {
            bail!(
                "{}: no {} to resume from (the run stopped before its first checkpoint?)",
                run.display(),
                gascn_core::train::trainer::LAST_FILE
            );
        }
        let mut t = Trainer::resume(run).with_context(|| format!("resuming {}", run.display()))?;
        if let Some(e) = a.epochs {
            t.set_epochs(e)?;
        }
        if a.threads.is_some() {
            t.set_threads(a.threads)?;
        }
        t
    } else {
        let (Some(data), Some(out)) = (&a.data, &a.out) else {
            bail!("--data and --out are required without --resume");
        };
        if !data.is_dir() {
            bail!("dataset folder {} does not exist", data.display());
        }
        if out.exists()
            && out
                .read_dir()
                .map(|mut d| d.next().is_some())
                .unwrap_or(true)
        {
            bail!(
                "run folder {} already exists; continue it with --resume {0} or choose another --out",
                out.display()
            );
        }
        Trainer::new(new_config(a)?, data, out).context("starting the run")?
    };
    warn_if_emulated(&trainer);
    install_ctrlc()?;
    let summary = run_with_progress(&mut trainer, a.json, None)?;
    report(&summary, a.json)
}

/// `--repeat CATEGORY:N` values as the config's map; a category named twice is an error.
fn parse_repeat(specs: &[String]) -> Result<std::collections::BTreeMap<String, usize>> {
    let mut out = std::collections::BTreeMap::new();
    for spec in specs {
        let parsed = spec
            .rsplit_once(':')
            .and_then(|(c, n)| Some((c, n.parse::<usize>().ok()?)))
            .filter(|(c, n)| !c.is_empty() && *n >= 1);
        let Some((category, n)) = parsed else {
            bail!("--repeat {spec:?}: expected CATEGORY:N with N ≥ 1 (for example ycb-dev:8)");
        };
        if out.insert(category.to_string(), n).is_some() {
            bail!("--repeat names {category:?} twice");
        }
    }
    Ok(out)
}

/// A bf16 run on a CPU that only emulates bf16 is an order of magnitude slower than fp32 — the
/// opposite of what the flag is for — so say so before the first step rather than let a
/// session's budget drain away.
fn warn_if_emulated(trainer: &Trainer) {
    let precision = trainer.config().precision;
    if precision == Precision::Bf16 && trainer.device() == Device::Cpu && !cpu_has_native_bf16() {
        eprintln!(
            "warning: this CPU has no native bf16 (AVX512-BF16): bf16 is emulated and a step is \
             about 13x slower than in fp32; --precision auto picks fp32 here"
        );
    }
}

/// Ctrl-C: the first sets [`STOP`] (the trainer finishes its step, saves and returns); a
/// second ends the process at once.
fn install_ctrlc() -> Result<()> {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        result = ctrlc::set_handler(|| {
            if STOP.swap(true, Ordering::SeqCst) {
                exit_now();
            }
            eprintln!(
                "gascn-cli: stopping after this step and saving (Ctrl-C again to exit at once, \
                 losing the steps since the last checkpoint)"
            );
        })
        .context("installing the Ctrl-C handler");
    });
    result
}

/// Ends the process with status 130 from the Ctrl-C handler's thread, without tearing it down.
///
/// `std::process::exit` would run the C++ static destructors, libtorch's global context among
/// them, while the training thread is still inside libtorch: its next matrix product then
/// fails ("Invalid (backend, op) pair" from `at::Context::float32Precision`) or crashes, and
/// the run ends with that error instead of the interrupt. `_exit` ends every thread where it
/// stands; every file is written atomically, so this loses only the unsaved steps (the next
/// resume removes a temporary file a write in progress leaves).
fn exit_now() -> ! {
    const MESSAGE: &[u8] = b"gascn-cli: interrupted again: exiting without saving\n";
    #[cfg(unix)]
    {
        // SAFETY: write(2) and _exit(2) are plain system calls on a static buffer; no Rust or
        // C++ state is touched, which is the point.
        unsafe {
            libc::write(2, MESSAGE.as_ptr().cast(), MESSAGE.len());
            libc::_exit(130);
        }
    }
    #[cfg(not(unix))]
    {
        use std::io::Write;
        let _ = std::io::stderr().write_all(MESSAGE);
        std::process::exit(130);
    }
}

/// Runs `trainer` to its last epoch (or Ctrl-C) behind a progress bar whose lines start with
/// `label`.
fn run_with_progress(trainer: &mut Trainer, json: bool, label: Option<&str>) -> Result<Summary> {
    let prefix = label.map(|l| format!("{l}: ")).unwrap_or_default();
    let bar = super::progress_bar(0, "steps", &prefix, json)?;
    let summary = trainer.run(
        &mut |p| match p {
            Progress::Started {
                total_steps,
                done_steps,
                ..
            } => {
                bar.set_length(*total_steps);
                bar.set_position(*done_steps);
                bar.reset_eta();
            }
            Progress::Step(r) => {
                bar.set_position(r.step);
                bar.set_message(format!(
                    "epoch {} loss {:.5} {:.1} samples/s",
                    r.epoch,
                    r.loss,
                    r.samples_per_s.unwrap_or(f64::NAN)
                ));
            }
            Progress::Eval(r) => bar.println(format!(
                "{prefix}epoch {}: val CD-L1 ×1e3 {:.3}, F-score@0.01 {:.3} ({} objects)",
                r.epoch,
                r.cd_l1 * CD_L1_DISPLAY_SCALE,
                r.f_score,
                r.objects.unwrap_or(0)
            )),
            Progress::Checkpoint { .. } => {}
        },
        &STOP,
    )?;
    bar.finish_and_clear();
    Ok(summary)
}

fn report(summary: &Summary, json: bool) -> Result<()> {
    if json {
        let v = serde_json::json!({
            "epochs": summary.epochs,
            "steps": summary.steps,
            "stopped": summary.stopped,
            "loss": summary.last_step.as_ref().map(|s| s.loss),
            "best_cd_l1": summary.best_cd_l1,
            "elapsed_s": summary.elapsed_s,
        });
        println!("{v}");
    } else {
        let what = if summary.stopped {
            "stopped after"
        } else {
            "trained"
        };
        println!(
            "{what} {} epochs ({} steps) in {:.1} s",
            summary.epochs, summary.steps, summary.elapsed_s
        );
        if let Some(s) = &summary.last_step {
            println!("last loss {:.5}", s.loss);
        }
        if let Some(b) = summary.best_cd_l1 {
            println!("best val CD-L1 ×1e3 {:.3}", b * CD_L1_DISPLAY_SCALE);
        }
        if summary.stopped {
            println!("continue with: gascn-cli train --resume <RUN_DIR>");
        }
    }
    Ok(())
}

/// The paper's §4.3 variants: (folder name, encoder, decoder).
const VARIANTS: [(&str, &str, &str); 4] = [
    ("gascn", "gat", "adaptive-grid"),
    ("a-folding-decoder", "gat", "folding"),
    ("b-pointnet-encoder", "pointnet", "adaptive-grid"),
    ("pcn", "pointnet", "folding"),
];

pub(super) fn ablation(a: &AblationArgs) -> Result<()> {
    if !a.data.is_dir() {
        bail!("dataset folder {} does not exist", a.data.display());
    }
    let chosen: Vec<_> = VARIANTS
        .iter()
        .filter(|(name, ..)| a.variants.is_empty() || a.variants.iter().any(|v| v == name))
        .collect();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    install_ctrlc()?;
    let mut rows = Vec::new();
    let mut run_dirs = Vec::new();
    for (name, encoder, decoder) in chosen {
        let dir = a.out.join(name);
        let cfg = TrainConfig {
            model: model_spec(&a.preset, Some(encoder), Some(decoder))?,
            epochs: a.epochs,
            batch_size: a.batch,
            lr: a.lr,
            lr_decay: a.lr_decay.parse()?,
            loss: gascn_core::train::LossConfig {
                alpha: a.alpha.parse()?,
                ..gascn_core::train::LossConfig::default()
            },
            seed: a.seed,
            val_limit: Some(a.val_limit),
            partial_points: a.partial_points,
            device: a.device.clone(),
            precision: a.precision.parse()?,
            threads: a.threads,
            ema: a.ema,
            ..TrainConfig::default()
        };
        let mut trainer = open_variant(&dir, cfg, &a.data)?;
        warn_if_emulated(&trainer);
        let params = {
            let vs = VarStore::new(Device::Cpu);
            Gascn::new(
                &vs.root(),
                &trainer.config().model.resolve()?,
                WeightInit::default(),
            )?;
            gascn_core::model::parameter_count(&vs)
        };
        let summary = run_with_progress(&mut trainer, a.json, Some(name))?;
        run_dirs.push(dir.clone());
        let log = read_log(dir.join(gascn_core::train::log::LOG_FILE))?;
        let best = log
            .evals
            .iter()
            .min_by(|x, y| x.cd_l1.total_cmp(&y.cd_l1))
            .cloned();
        rows.push(serde_json::json!({
            "variant": name,
            "encoder": encoder,
            "decoder": decoder,
            "parameters": params,
            "epochs": summary.epochs,
            "elapsed_s": summary.elapsed_s,
            "best_epoch": best.as_ref().map(|e| e.epoch),
            "best_cd_l1": best.as_ref().map(|e| e.cd_l1),
            "best_cd_l2": best.as_ref().map(|e| e.cd_l2),
            "best_f_score": best.as_ref().map(|e| e.f_score),
        }));
        if summary.stopped {
            println!("stopped in {name}; rerun the same command to continue",);
            return Ok(());
        }
    }
    let table = serde_json::json!({
        "preset": a.preset,
        "data": a.data,
        "variants": rows,
    });
    let json_path = a.out.join("ablation.json");
    gascn_core::io::write_atomic(&json_path, |w| {
        serde_json::to_writer_pretty(&mut *w, &table)
            .map_err(|e| gascn_core::Error::io(&json_path, e.into()))?;
        Ok(())
    })?;
    if a.json {
        println!("{table}");
    } else {
        println!(
            "{:<20} {:>10} {:>7} {:>14} {:>14} {:>8}",
            "variant", "params", "epochs", "CD-L1 ×1e3", "CD-L2 ×1e4", "F@1%"
        );
        for r in table["variants"].as_array().into_iter().flatten() {
            let f = |k: &str, s: f64| {
                r[k].as_f64()
                    .map_or("-".into(), |v| format!("{:.3}", v * s))
            };
            println!(
                "{:<20} {:>10} {:>7} {:>14} {:>14} {:>8}",
                r["variant"].as_str().unwrap_or("?"),
                r["parameters"],
                r["epochs"],
                f("best_cd_l1", CD_L1_DISPLAY_SCALE),
                f("best_cd_l2", CD_L2_DISPLAY_SCALE),
                f("best_f_score", 1.0),
            );
        }
        println!("wrote {}", json_path.display());
    }
    super::plot::plot_runs(&run_dirs, &a.out, 0)
}

/// Resumes the variant's run in `dir`, or starts it when it has no checkpoint yet.
fn open_variant(dir: &Path, cfg: TrainConfig, data: &Path) -> Result<Trainer> {
    if dir.join(gascn_core::train::trainer::LAST_FILE).is_file() {
        let mut t = Trainer::resume(dir).with_context(|| format!("resuming {}", dir.display()))?;
        if t.config().model != cfg.model
            || t.config().batch_size != cfg.batch_size
            || t.config().ema != cfg.ema
        {
            bail!(
                "{} holds a run with another network, batch size or --ema; use a new --out",
                dir.display()
            );
        }
        t.set_epochs(cfg.epochs)?;
        return Ok(t);
    }
    // A run killed before its first checkpoint left only config.json and an empty log (and
    // perhaps the temporary file of a write in progress): nothing to keep, so start it again.
    gascn_core::io::remove_stale_temps(dir, |_| true)?;
    if dir.exists() {
        for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
            let entry = entry?;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name != "config.json" && name != "log.jsonl" {
                bail!(
                    "{} holds {name} but no checkpoint; it is not an interrupted ablation run, remove it or use a new --out",
                    dir.display()
                );
            }
            std::fs::remove_file(entry.path())
                .with_context(|| format!("removing {}", entry.path().display()))?;
        }
    }
    Trainer::new(cfg, data, dir).with_context(|| format!("starting {}", dir.display()))
}
