//! Adaptive-grid densification (§3.2.2): the SIMD kernel against its scalar twin.
//!
//! `cargo bench -p gascn-core --bench grid`. Sizes: 1,024 coarse points (a frame of the
//! model's host-side inference path, single-threaded) and 16,384 (parallel with rayon), g = 4.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gascn_core::grid::{densify, densify_into, densify_scalar, GridConfig};

/// Deterministic coarse points spread over a unit sphere-ish shell, with varied normals and σ.
fn inputs(m: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>) {
    let centers = (0..m).map(|i| {
        let t = i as f32 * 0.618_034;
        [t.sin(), (1.3 * t).cos(), (0.7 * t).sin()]
    });
    let normals = (0..m).map(|i| {
        let t = i as f32 * 0.414_213_5;
        [t.cos(), (2.1 * t).sin(), (0.9 * t).cos() - 0.2]
    });
    let sigma = (0..m).map(|i| 0.5 + (i % 17) as f32 * 0.05);
    (centers.collect(), normals.collect(), sigma.collect())
}

fn bench_densify(c: &mut Criterion) {
    let cfg = GridConfig::default();
    let mut group = c.benchmark_group("grid_densify");
    for m in [1024usize, 16384] {
        let (p, n, s) = inputs(m);
        group.throughput(Throughput::Elements((m * cfg.samples_per_point()) as u64));
        let id = format!("{m}x{}", cfg.samples_per_point());
        group.bench_with_input(BenchmarkId::new("simd", &id), &m, |b, _| {
            b.iter(|| densify(black_box(&p), black_box(&n), black_box(&s), &cfg))
        });
        let mut out = vec![[0.0f32; 3]; m * cfg.samples_per_point()];
        group.bench_with_input(BenchmarkId::new("simd_into", &id), &m, |b, _| {
            b.iter(|| densify_into(black_box(&p), black_box(&n), black_box(&s), &cfg, &mut out))
        });
        group.bench_with_input(BenchmarkId::new("scalar", &id), &m, |b, _| {
            b.iter(|| densify_scalar(black_box(&p), black_box(&n), black_box(&s), &cfg))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_densify);
criterion_main!(benches);
