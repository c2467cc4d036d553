//! End-to-end `Completer::complete` latency (one cloud) and `complete_batch` throughput on the
//! CPU — everything a user's call pays: normalisation, resampling to 2,048 points, the kd-tree
//! graphs, the network, the scan merged in and the map back.
//!
//! First the bundled default model on the bundled real scan (the YCB cup,
//! `examples/data/065-c_cups_partial.pcd`), as `gascn-cli complete` runs it (scan kept) and
//! raw: the merge's cost depends on where the predicted points lie, so this is the number
//! for issue 13's latency bar; the cup with its camera known (free space carved); the same cup as a dense scan (16 × its points, scan kept); and a planar scan (a flat ring: its footprint carved). Then the `cpu` (the default model's network), `paper`,
//! `small` and `pcn` (PCN's layout at paper sizes) presets with random weights, fp32 and
//! bf16, raw (the network's speed does not depend on its weights).
//!
//! `cargo bench -p gascn-core --bench complete` (set `RAYON_NUM_THREADS`/`--threads` as the
//! README's table says).

use std::collections::BTreeMap;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gascn_core::complete::{Completer, CompleterOptions};
use gascn_core::model::{save_checkpoint, Gascn, ModelConfig, Precision, WeightInit};
use gascn_core::{Coords, Point3};

/// The camera centre of `examples/data/065-c_cups_partial.pcd` (metres, the mesh's frame).
const CUP_CAMERA: [f64; 3] = [0.068747, -0.020935, 0.013582];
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

/// A flat ring lying on a table seen from above (a scissors' finger ring: 4 cm across the
/// outside, a 2 cm hole), 1 mm returns.
fn flat_ring() -> Vec<Point3> {
    let mut ring = Vec::new();
    for i in -40..=40 {
        for j in -40..=40 {
            let (x, y) = (i as f32 * 0.001, j as f32 * 0.001);
            if (0.02..=0.04).contains(&x.hypot(y)) {
                ring.push([x, y, 0.004]);
            }
        }
    }
    ring
}

fn completer(dir: &std::path::Path, preset: &str, precision: Precision) -> Completer {
    let path = dir.join(format!("{preset}.safetensors"));
    if !path.exists() {
        let cfg = ModelConfig::preset(preset).expect("preset");
        let vs = VarStore::new(Device::Cpu);
        Gascn::new(&vs.root(), &cfg, WeightInit::default()).expect("model");
        save_checkpoint(&path, &vs, &cfg, &BTreeMap::new()).expect("save");
    }
    Completer::from_checkpoint(
        &path,
        CompleterOptions {
            device: "cpu".into(),
            precision,
            batch_size: 8,
            keep_input: false,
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
    let cup = gascn_core::io::read_point_cloud(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/data/065-c_cups_partial.pcd"),
    )
    .expect("the bundled scan");
    let cup = cup.points;
    // A dense scan like a 640×480 camera's close up (~76,000 points on the object): the cup's
    // points 16 times, each copy offset by under a tenth of a millimetre. The merge's refill
    // sorts the scan, so its cost grows with the scan's size.
    let dense: Vec<Point3> = (0..16)
        .flat_map(|k| {
            let o = [k % 4, (k / 4) % 4, k % 3].map(|v| (v as f32 - 1.5) * 2e-5);
            cup.iter()
                .map(move |p| [p[0] + o[0], p[1] + o[1], p[2] + o[2]])
        })
        .collect();
    for keep_input in [true, false] {
        let comp = Completer::default_model(CompleterOptions {
            device: "cpu".into(),
            keep_input,
            ..CompleterOptions::default()
        })
        .expect("the bundled model");
        let name = if keep_input { "scan kept" } else { "raw" };
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("default cup single {name}"), |b| {
            b.iter(|| comp.complete(&cup).expect("complete"));
        });
        if keep_input {
            g.bench_function(format!("default dense cup single {name}"), |b| {
                b.iter(|| comp.complete(&dense).expect("complete"));
            });
            // The camera that took the bundled scan (`gascn-cli scan … --seed 1` prints it):
            // free space carved before the merge (`complete --camera`).
            let camera = Some(CUP_CAMERA);
            g.bench_function("default cup single camera", |b| {
                b.iter(|| {
                    comp.complete_seen_from(Coords::F32(&cup), camera)
                        .expect("complete")
                });
            });
            // A planar scan (a flat ring 4 cm across, 1 mm returns, 3,770 points): the
            // predicted points off its footprint are carved before the merge.
            let ring = flat_ring();
            g.bench_function("default flat ring single scan kept", |b| {
                b.iter(|| comp.complete(&ring).expect("complete"));
            });
        }
    }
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
