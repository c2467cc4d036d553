//! The virtual depth camera: one render of a ~16k-triangle sphere at PCN's 160 × 120 and at
//! VGA, and a full 8-view PCN scan (rendered in parallel, realistic sensor model).
//!
//! `cargo bench -p gascn-core --bench camera`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use gascn_core::camera::{
    render_depth, scan, Intrinsics, NoisePreset, Pose, ScanConfig, SensorModel,
};
use gascn_core::TriMesh;

/// A unit sphere of about 16k triangles (the procedural primitive, so the bench and the
/// shapes share one tessellation).
fn sphere() -> TriMesh {
    gascn_core::shapes::primitives::unit_sphere(64, 128)
}

fn bench_render(c: &mut Criterion) {
    let mesh = sphere();
    let pose = Pose::look_at([1.5, 1.2, 2.0], [0.0; 3], [0.0, 0.0, 1.0]).expect("pose");
    let mut group = c.benchmark_group("camera_render");
    let sizes = [
        Intrinsics::default(),
        Intrinsics::centered(640, 480, 400.0).expect("intrinsics"),
    ];
    for k in sizes {
        let id = format!("{}tri_{}x{}", mesh.len(), k.width, k.height);
        group.bench_with_input(BenchmarkId::from_parameter(id), &k, |b, k| {
            b.iter(|| render_depth(black_box(&mesh), k, &pose))
        });
    }
    group.finish();
}

fn bench_scan(c: &mut Criterion) {
    let mesh = sphere();
    let mut group = c.benchmark_group("camera_scan");
    for preset in [NoisePreset::Off, NoisePreset::Realistic] {
        let config = ScanConfig {
            sensor: SensorModel::preset(preset),
            seed: 3,
            ..ScanConfig::default()
        };
        let id = format!("8views_160x120_{preset:?}");
        group.bench_with_input(BenchmarkId::from_parameter(id), &config, |b, cfg| {
            b.iter(|| scan(black_box(&mesh), cfg).expect("scan"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_render, bench_scan);
criterion_main!(benches);
