//! Criterion benches of the geometric kernels at the sizes GASCN uses: the encoder's kNN graph
//! (k = 20 on 2,048 and 16,384 points), the decoder's coarse graph (k = 5 on 1,024), and exact
//! Chamfer metrics (16,384 vs 16,384, and a batch of 32 such pairs).
//!
//! Data: area-uniform samples of a unit sphere surface, scaled into [-0.5, 0.5]³, as in
//! `../shared/bench/peer_bench.py`. Timings include the kd-tree builds.
//! Run: `cargo bench -p gascn-core --bench kernels`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gascn_core::chamfer;
use gascn_core::knn::{knn, KnnOptions};
use gascn_core::Point3;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn sphere(n: usize, seed: u64, jitter: f32) -> Vec<Point3> {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| loop {
            let v: [f32; 3] = [
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            ];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if (0.1..=1.0).contains(&l) {
                let j = |r: &mut rand::rngs::StdRng| jitter * r.random_range(-1.0f32..1.0);
                break [
                    0.5 * v[0] / l + j(&mut r),
                    0.5 * v[1] / l + j(&mut r),
                    0.5 * v[2] / l + j(&mut r),
                ];
            }
        })
        .collect()
}

fn bench_knn(c: &mut Criterion) {
    let mut g = c.benchmark_group("knn");
    for (n, k) in [(2048usize, 20usize), (16384, 20), (1024, 5)] {
        let pts = sphere(n, n as u64, 0.0);
        g.bench_with_input(BenchmarkId::new(format!("k{k}"), n), &pts, |b, pts| {
            b.iter(|| knn(black_box(pts), k, &KnnOptions::default()).expect("valid input"));
        });
    }
    g.finish();
}

fn bench_chamfer(c: &mut Criterion) {
    let mut g = c.benchmark_group("chamfer");
    let gt = sphere(16384, 1, 0.0);
    let pred = sphere(16384, 2, 0.002);
    g.bench_function("16384v16384", |b| {
        b.iter(|| chamfer::chamfer(black_box(&pred), black_box(&gt), 0.01).expect("valid input"));
    });
    let pairs_owned: Vec<(Vec<Point3>, Vec<Point3>)> = (0..32)
        .map(|i| (sphere(16384, 100 + i, 0.002), sphere(16384, 200 + i, 0.0)))
        .collect();
    let pairs: Vec<(&[Point3], &[Point3])> = pairs_owned
        .iter()
        .map(|(a, b)| (a.as_slice(), b.as_slice()))
        .collect();
    g.sample_size(10);
    g.bench_function("batch32_16384v16384", |b| {
        b.iter(|| chamfer::metrics_batch(black_box(&pairs), 0.01).expect("valid input"));
    });
    g.finish();
}

criterion_group!(benches, bench_knn, bench_chamfer);
criterion_main!(benches);
