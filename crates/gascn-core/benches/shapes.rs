//! Procedural shapes: time to generate one object of each category, and a mixed batch through
//! `generate_many` (rayon over the available cores).
//!
//! `cargo bench -p gascn-core --bench shapes`. Throughput is reported in objects per second.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gascn_core::shapes::{generate, generate_many, Category};

/// Seeds cycled through per category so the timing averages over shape variants.
const SEEDS: u64 = 16;
/// Objects per category in the parallel batch.
const BATCH: usize = 32;

fn bench_generate(c: &mut Criterion) {
    let mut group = c.benchmark_group("shapes_generate");
    group.throughput(Throughput::Elements(1));
    for category in Category::ALL {
        let mut seed = 0u64;
        group.bench_with_input(
            BenchmarkId::from_parameter(category),
            &category,
            |b, &cat| {
                b.iter(|| {
                    seed = (seed + 1) % SEEDS;
                    generate(black_box(cat), black_box(seed))
                })
            },
        );
    }
    group.finish();
}

fn bench_mixed_batch(c: &mut Criterion) {
    let mut group = c.benchmark_group("shapes_generate_many");
    group.sample_size(10);
    group.throughput(Throughput::Elements((BATCH * Category::ALL.len()) as u64));
    group.bench_function("all_categories", |b| {
        b.iter(|| {
            Category::ALL
                .iter()
                .map(|&cat| generate_many(cat, BATCH, black_box(3)).len())
                .sum::<usize>()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_generate, bench_mixed_batch);
criterion_main!(benches);
