//! `train`: run or resume a training run with a progress bar and Ctrl-C handling.

use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, Context, Result};
use gascn_core::chamfer::CD_L1_DISPLAY_SCALE;
use gascn_core::train::{Progress, TrainConfig, Trainer};
use indicatif::{ProgressBar, ProgressStyle};

use super::TrainArgs;

/// Set by the Ctrl-C handler; the trainer stops after the current step.
static STOP: AtomicBool = AtomicBool::new(false);

fn new_config(a: &TrainArgs) -> TrainConfig {
    let d = TrainConfig::default();
    TrainConfig {
        model: gascn_core::train::ModelSpec::Preset(
            a.preset.clone().unwrap_or_else(|| "small".into()),
        ),
        epochs: a.epochs.unwrap_or(d.epochs),
        batch_size: a.batch.unwrap_or(d.batch_size),
        lr: a.lr.unwrap_or(d.lr),
        device: a.device.clone().unwrap_or(d.device.clone()),
        seed: a.seed.unwrap_or(d.seed),
        partial_points: a.partial_points.unwrap_or(d.partial_points),
        eval_every: a.eval_every.unwrap_or(d.eval_every),
        val_limit: a.val_limit.or(d.val_limit),
        augment: !a.no_augment,
        threads: a.threads,
        ..d
    }
}

pub(super) fn train(a: &TrainArgs) -> Result<()> {
    let mut trainer = if let Some(run) = &a.resume {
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
        Trainer::new(new_config(a), data, out).context("starting the run")?
    };
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    })
    .context("installing the Ctrl-C handler")?;

    let bar = if a.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}  ETA {eta}",
        )
        .context("progress template")?
        .progress_chars("=> "),
    );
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
                "epoch {}: val CD-L1 ×1e3 {:.3}, F-score@0.01 {:.3} ({} objects)",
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
    if a.json {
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
