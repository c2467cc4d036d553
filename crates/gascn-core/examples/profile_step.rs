//! Where a training step's time goes: the phases of one step of `gascn-cli train` (data,
//! encoder, decoder, the loss's neighbour search and its differentiable part, backward, Adam)
//! timed separately on a real dataset, median of `--steps` steps after warm-up, plus the kNN
//! graphs and the neighbour search on their own.
//!
//! `cargo run --release -p gascn-core --example profile_step -- DATA [--preset cpu]
//!  [--weights CKPT] [--batch 8] [--steps 10] [--threads 2] [--precision fp32]
//!  [--partial-points 2048] [--complete-points N]`
//!
//! With `--weights` the network is the checkpoint's own (its config, not `--preset`'s).
//! `--complete-points` as `train`'s (absent or 0: the data's own complete clouds).

use gascn_core::chamfer::tensor::{nearest_indices, NeighbourSearch};
use gascn_core::data::{Augment, Loader};
use gascn_core::data::{Dataset, Split};
use gascn_core::model::graph::knn_graph;
use gascn_core::model::Precision;
use gascn_core::train::{completion_loss, LossConfig};
mod common;

use common::arg;
use std::collections::BTreeMap;
use std::time::Instant;
use tch::Tensor;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> gascn_core::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = args
        .get(1)
        .expect("usage: profile_step DATA [--preset P] ...");
    let preset: String = arg(&args, "--preset", "cpu".to_string());
    let batch: usize = arg(&args, "--batch", 8);
    let steps: usize = arg(&args, "--steps", 10);
    let threads: i32 = arg(&args, "--threads", 2);
    let precision: Precision = arg(&args, "--precision", Precision::Fp32);
    tch::set_num_threads(threads);
    gascn_core::memory::reuse_freed_memory();
    let weights: String = arg(&args, "--weights", String::new());
    let (vs, cfg, mut model) = common::network(&preset, &weights)?;
    model.set_precision(precision);
    let mut params = vs.trainable_variables();
    let mut moments = gascn_core::train::zero_moments(&params)?;
    let dataset = Dataset::open(data, Split::Train)?;
    // `train --complete-points`: the loss's target size, the neighbour search's cost.
    let complete: usize = arg(&args, "--complete-points", 0);
    let mut loading =
        common::train_loader(batch, Augment::TRAIN, (complete > 0).then_some(complete));
    // `train --partial-points`: the network's input size, the encoder's cost.
    loading.partial_points = Some(arg(&args, "--partial-points", 2048));
    let loader = Loader::new(&dataset, loading)?;
    let loss_cfg = LossConfig {
        alpha: gascn_core::train::AlphaSchedule::Constant(1.0),
        ..LossConfig::default()
    };
    let mut times: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let mut batches = loader.epoch(0);
    if args.iter().any(|a| a == "--forward-only") {
        // For `perf record`: nothing but the forward pass, without autograd.
        let b = batches.next().expect("a batch")?;
        let (flat, n) = b.stacked_partials()?;
        let input = Tensor::from_slice(&flat).view([b.len() as i64, n as i64, 3]);
        let t = Instant::now();
        for _ in 0..steps {
            tch::no_grad(|| model.forward(&input, None))?;
        }
        println!(
            "forward: {:.1} ms",
            t.elapsed().as_secs_f64() * 1e3 / steps as f64
        );
        return Ok(());
    }
    for s in 0..steps + 2 {
        let mut lap = Instant::now();
        let mut mark = |name: &'static str, times: &mut BTreeMap<&str, Vec<f64>>| {
            let ms = lap.elapsed().as_secs_f64() * 1e3;
            lap = Instant::now();
            if s >= 2 {
                times.entry(name).or_default().push(ms);
            }
        };
        let b = batches.next().expect("enough batches")?;
        let (flat, n) = b.stacked_partials()?;
        let input = Tensor::from_slice(&flat).view([b.len() as i64, n as i64, 3]);
        let (flat, m) = b.stacked_completes()?;
        let gt = Tensor::from_slice(&flat).view([b.len() as i64, m as i64, 3]);
        mark("1 data", &mut times);
        let latent = model.encode(&input, None)?;
        mark("2 encoder", &mut times);
        let out = model.decode(&latent)?;
        mark("3 decoder", &mut times);
        let _ = nearest_indices(&out.fine, &gt, NeighbourSearch::Auto)?;
        mark("4a loss: fine search only (repeated in 4b)", &mut times);
        let _ = nearest_indices(&out.coarse, &gt, NeighbourSearch::Auto)?;
        mark("4a loss: coarse search only (repeated in 4b)", &mut times);
        let parts = completion_loss(&out.coarse, &out.fine, &gt, &loss_cfg, 0)?;
        mark("4b loss", &mut times);
        for p in &mut params {
            p.zero_grad();
        }
        parts.total.backward();
        mark("5 backward", &mut times);
        let adam = gascn_core::train::AdamConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        gascn_core::train::adam_step(params.iter_mut(), &mut moments, 1e-4, &adam, s as u64 + 1)?;
        mark("6 adam", &mut times);
        tch::no_grad(|| -> gascn_core::Result<()> {
            let _ = knn_graph(&input, &vec![input.size()[1]; b.len()], cfg.k)?;
            mark("7 knn graph of the input (inside 2)", &mut times);
            let m = out.coarse.size()[1];
            let _ = knn_graph(&out.coarse, &vec![m; b.len()], cfg.coarse_k)?;
            mark("8 knn graph of the coarse points (inside 3)", &mut times);
            let _ = model.forward(&input, None)?;
            mark("9 forward without autograd", &mut times);
            let host = |t: &Tensor| -> Vec<[f32; 3]> {
                let v =
                    Vec::<f32>::try_from(&t.get(0).contiguous().view([-1])).expect("a float cloud");
                v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
            };
            let (f0, g0) = (host(&out.fine), host(&gt));
            mark("(copy out)", &mut times);
            let nn = gascn_core::knn::nearest(&f0, &g0)?;
            if s == 2 {
                let mut d = nn.distances.clone();
                d.sort_by(f64::total_cmp);
                let q = |p: f64| d[((d.len() - 1) as f64 * p) as usize];
                let (lo, hi) = g0
                    .iter()
                    .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                        (
                            [0, 1, 2].map(|i| lo[i].min(p[i])),
                            [0, 1, 2].map(|i| hi[i].max(p[i])),
                        )
                    });
                println!("fine→gt distance quantiles 10/50/90/99 %: {:.4} {:.4} {:.4} {:.4}; gt box {lo:?}..{hi:?}", q(0.1), q(0.5), q(0.9), q(0.99));
            }
            mark("(quantiles)", &mut times);
            let _ = gascn_core::knn::nearest(&f0, &g0)?;
            mark("10a nearest fine→gt, cloud 0, grid", &mut times);
            let _ = gascn_core::knn::nearest(&g0, &f0)?;
            mark("10b nearest gt→fine, cloud 0, grid", &mut times);
            let _ = gascn_core::knn::KdIndex::build(&g0)?.nearest(&f0)?;
            mark("10c nearest fine→gt, cloud 0, kd-tree", &mut times);
            let _ = gascn_core::knn::KdIndex::build(&f0)?.nearest(&g0)?;
            mark("10d nearest gt→fine, cloud 0, kd-tree", &mut times);
            Ok(())
        })?;
    }
    let mut total = 0.0;
    let network = if weights.is_empty() {
        format!("preset {preset} from initialisation")
    } else {
        format!(
            "{weights} ({} parameters)",
            gascn_core::model::parameter_count(&vs)
        )
    };
    println!(
        "{network}, batch {batch}, {threads} threads, {precision}, median of {steps} steps (ms):"
    );
    for (name, v) in &mut times {
        let med = median(v);
        if name.starts_with(['1', '2', '3', '5', '6']) || name.starts_with("4b") {
            total += med;
        }
        println!("  {name:<48} {med:9.1}");
    }
    println!(
        "  {:<48} {total:9.1}  → {:.1} samples/s",
        "step (1+2+3+4b+5+6)",
        batch as f64 / total * 1e3
    );
    Ok(())
}
