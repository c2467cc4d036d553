//! Criterion bench of one training-loss step (forward + backward of the Eq. 16 Chamfer loss)
//! at the paper's sizes, B = 4: the fine output (16,384 vs 16,384 ground-truth points) and the
//! coarse output (1,024 vs 16,384). Compares the host kd-tree / cell-grid index search
//! ([`NeighbourSearch::KdTree`], the CPU default) with the chunked `cdist` + `min` brute force
//! ([`NeighbourSearch::Brute`], the CUDA path), both on CPU tensors.
//!
//! Data: area-uniform samples of a sphere of radius 0.5, the prediction jittered by ±0.002.
//! Run: `cargo bench -p gascn-core --bench loss` (the 16k brute force takes seconds a step).

use criterion::{criterion_group, criterion_main, Criterion};
use gascn_core::chamfer::tensor::{nearest_distances_with, DistanceOptions, NeighbourSearch};
use rand::{RngExt, SeedableRng};
use std::time::Duration;
use tch::{Kind, Tensor};

fn sphere(b: usize, n: usize, seed: u64, jitter: f32) -> Tensor {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let mut v = Vec::with_capacity(b * n * 3);
    while v.len() < b * n * 3 {
        let p: [f32; 3] = [
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        ];
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if (0.1..=1.0).contains(&l) {
            for c in p {
                v.push(0.5 * c / l + jitter * r.random_range(-1.0f32..1.0));
            }
        }
    }
    Tensor::from_slice(&v).view([b as i64, n as i64, 3])
}

/// One loss step: distances both ways, Eq. 16 per element, batch mean, backward.
fn step(pred: &Tensor, gt: &Tensor, search: NeighbourSearch) {
    let opts = DistanceOptions {
        search,
        ..DistanceOptions::default()
    };
    let (d_ab, d_ba) = nearest_distances_with(pred, gt, &opts).expect("valid input");
    let loss = (d_ab.mean_dim(1, false, None::<Kind>) + d_ba.mean_dim(1, false, None::<Kind>))
        .mean(None::<Kind>);
    loss.backward();
}

fn bench_loss(c: &mut Criterion) {
    let mut g = c.benchmark_group("loss_step_b4");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    let gt = sphere(4, 16_384, 1, 0.0);
    for (name, n) in [
        ("fine_16384v16384", 16_384usize),
        ("coarse_1024v16384", 1_024),
    ] {
        let pred = sphere(4, n, 2, 0.002).set_requires_grad(true);
        for (label, search) in [
            ("kdtree", NeighbourSearch::KdTree),
            ("brute", NeighbourSearch::Brute),
        ] {
            g.bench_function(format!("{name}/{label}"), |b| {
                b.iter(|| step(&pred, &gt, search));
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_loss);
criterion_main!(benches);
