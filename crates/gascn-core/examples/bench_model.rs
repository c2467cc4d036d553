//! The network's training step and inference, timed the way `benches/twin.py` times its
//! PyTorch-eager twin, so `scripts/bench --model` can put the two side by side (issue 14).
//!
//! - Training step: forward, the exact Chamfer-L1 loss `CD(coarse) + CD(fine)` (α = 1), backward
//!   and the trainer's own Adam update ([`gascn_core::train::adam_step`]), batch `--batch` of
//!   2,048-point partials against 16,384-point ground truths.
//! - Inference: the network's forward without autograd on one cloud and on a batch of 8.
//!
//! Inputs are the first batches of a PCN-layout dataset (`--data DIR`) or, without one,
//! synthetic clouds (a noisy sphere cap as partial, the sphere as ground truth; seed 0).
//! Prints one JSON object: medians, p90, min (ms) and samples/s.
//!
//! `cargo run --release -p gascn-core --example bench_model -- --preset cpu --precision fp32
//!  [--data DIR] [--weights CKPT] [--batch 8] [--steps 10] [--infer-reps 30] [--threads 2]`
//!
//! With `--weights` the network is the checkpoint's own (its config, not `--preset`'s), as
//! in the twin (`benches/twin.py --weights`).

use gascn_core::chamfer::tensor::completion_loss as chamfer_loss;
use gascn_core::data::{Augment, Dataset, Loader, Split};
use gascn_core::model::Precision;
use gascn_core::train::{adam_step, zero_moments, AdamConfig};
mod common;

use common::arg;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// `(median, p90, min)` of `ms`.
fn stats(ms: &mut [f64]) -> (f64, f64, f64) {
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), ms[0])
}

/// A noisy unit-sphere cap (partial) and the whole sphere (ground truth), `[B, N, 3]`.
fn synthetic(b: i64, n: i64, m: i64) -> (Tensor, Tensor) {
    let opts = (Kind::Float, Device::Cpu);
    let on_sphere = |count: i64| {
        let p = Tensor::randn([b, count, 3], opts);
        &p / p.norm_scalaropt_dim(2.0, [-1i64].as_slice(), true)
    };
    let gt = on_sphere(m);
    // Upper half as the partial, with 1 % noise.
    let cap = on_sphere(2 * n);
    let z = cap.select(-1, 2).abs().unsqueeze(-1);
    let x = Tensor::cat(&[cap.narrow(2, 0, 2), z], -1).narrow(1, 0, n);
    (&x + Tensor::randn([b, n, 3], opts) * 0.01, gt)
}

fn batch_from(data: &str, b: usize) -> gascn_core::Result<(Tensor, Tensor)> {
    let dataset = Dataset::open(data, Split::Train)?;
    let loader = Loader::new(
        &dataset,
        common::train_loader(b, Augment::NONE, Some(16384)),
    )?;
    let batch = loader.epoch(0).next().expect("a batch")?;
    let (p, n) = batch.stacked_partials()?;
    let (g, m) = batch.stacked_completes()?;
    let (b, n, m) = (batch.len() as i64, n as i64, m as i64);
    Ok((
        Tensor::from_slice(&p).view([b, n, 3]),
        Tensor::from_slice(&g).view([b, m, 3]),
    ))
}

fn main() -> gascn_core::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let preset: String = arg(&args, "--preset", "cpu".to_string());
    let precision: Precision = arg(&args, "--precision", Precision::Fp32);
    let batch: i64 = arg(&args, "--batch", 8);
    let steps: usize = arg(&args, "--steps", 10);
    let infer_reps: usize = arg(&args, "--infer-reps", 30);
    let threads: i32 = arg(&args, "--threads", 2);
    let data: String = arg(&args, "--data", String::new());
    tch::set_num_threads(threads);
    tch::manual_seed(0);
    gascn_core::memory::reuse_freed_memory();

    let weights: String = arg(&args, "--weights", String::new());
    // Trained weights: the loss's neighbour search depends on how far the predictions are
    // from the surface (at initialisation it is an order of magnitude slower).
    let (vs, cfg, mut model) = common::network(&preset, &weights)?;
    model.set_precision(precision);
    let mut params = vs.trainable_variables();
    let mut moments = zero_moments(&params)?;
    let adam = AdamConfig {
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-8,
    };
    let (input, gt) = if data.is_empty() {
        synthetic(batch, 2048, cfg.fine_points())
    } else {
        batch_from(&data, batch as usize)?
    };

    let mut train_ms = Vec::new();
    for s in 0..steps + 2 {
        let t = Instant::now();
        let out = model.forward(&input, None)?;
        let loss = chamfer_loss(&out.coarse, &out.fine, &gt, 1.0)?;
        for p in &mut params {
            p.zero_grad();
        }
        loss.f_backward()?;
        adam_step(params.iter_mut(), &mut moments, 1e-4, &adam, s as u64 + 1)?;
        if s >= 2 {
            train_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    // Inference as a `Completer` runs it: in bf16 the Linear weights are cast once.
    model.freeze_for_inference()?;
    let infer = |x: &Tensor| -> gascn_core::Result<(f64, f64, f64)> {
        let mut ms = Vec::new();
        for r in 0..infer_reps + 3 {
            let t = Instant::now();
            tch::no_grad(|| model.forward(x, None))?;
            if r >= 3 {
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        Ok(stats(&mut ms))
    };
    let one = infer(&input.narrow(0, 0, 1).contiguous())?;
    let eight = infer(&input.narrow(0, 0, 8.min(batch)).contiguous())?;
    let (med, p90, min) = stats(&mut train_ms);
    println!(
        "{}",
        serde_json::json!({
            "impl": "gascn",
            "preset": preset,
            "precision": precision.name(),
            "threads": threads,
            "batch": batch,
            "data": if data.is_empty() { "synthetic".to_string() } else { data },
            "weights": if weights.is_empty() { "init".to_string() } else { weights },
            "fine_points": cfg.fine_points(),
            "parameters": gascn_core::model::parameter_count(&vs),
            "train_step_ms": {"median": med, "p90": p90, "min": min},
            "train_samples_per_s": batch as f64 / med * 1e3,
            "infer_1_ms": {"median": one.0, "p90": one.1, "min": one.2},
            "infer_8_ms": {"median": eight.0, "p90": eight.1, "min": eight.2},
            "infer_8_clouds_per_s": 8.0 / eight.0 * 1e3,
        })
    );
    Ok(())
}
