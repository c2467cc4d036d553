//! End-to-end `Completer::complete` latency (one cloud) and `complete_batch` throughput on the
//! CPU, for the `cpu` (the default model's network in training, 16,384 points), `paper`,
//! `small` and `pcn` (PCN's layout at paper sizes) presets, fp32 and bf16 — everything a user's call pays: normalisation, resampling to 2,048 points, the
//! kd-tree graphs, the network and the map back. Random weights (speed does not depend on
//! them).
//!
//! `cargo bench -p gascn-core --bench complete` (set `RAYON_NUM_THREADS`/`--threads` as the
//! README's table says).

use std::collections::BTreeMap;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gascn_core::complete::{Completer, CompleterOptions};
use gascn_core::model::{save_checkpoint, Gascn, ModelConfig, Precision};
use gascn_core::Point3;
use tch::{nn::VarStore, Device};

/// A scan-like input: the visible half of an ellipsoid, 3,000 points.
fn scan() -> Vec<Point3> {
    (0..3000)
        .map(|i| {
            let z = (i as f32 + 0.5) / 3000.0;
            let phi = i as f32 * 2.399_963;
            let rho = (1.0 - z * z).sqrt();
            [0.04 * rho * phi.cos(), 0.06 * rho * phi.sin(), 0.1 * z]
        })
        .collect()
}

fn completer(dir: &std::path::Path, preset: &str, precision: Precision) -> Completer {
    let path = dir.join(format!("{preset}.safetensors"));
    if !path.exists() {
        let cfg = ModelConfig::preset(preset).expect("preset");
        let vs = VarStore::new(Device::Cpu);
        Gascn::new(&vs.root(), &cfg).expect("model");
        save_checkpoint(&path, &vs, &cfg, &BTreeMap::new()).expect("save");
    }
    Completer::from_checkpoint(
        &path,
        CompleterOptions {
            device: "cpu".into(),
            precision,
            batch_size: 8,
            ..CompleterOptions::default()
        },
    )
    .expect("load")
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let cloud = scan();
    let batch: Vec<&[Point3]> = (0..8).map(|_| &cloud[..]).collect();
    let mut g = c.benchmark_group("complete");
    g.sample_size(10);
    for preset in ["cpu", "paper", "small", "pcn"] {
        for precision in [Precision::Fp32, Precision::Bf16] {
            let comp = completer(dir.path(), preset, precision);
            g.throughput(Throughput::Elements(1));
            g.bench_function(format!("{preset} {precision} single"), |b| {
                b.iter(|| comp.complete(&cloud).expect("complete"));
            });
            g.throughput(Throughput::Elements(8));
            g.bench_function(format!("{preset} {precision} batch8"), |b| {
                b.iter(|| {
                    for r in comp.complete_batch(&batch) {
                        r.expect("complete");
                    }
                });
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
