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

/// A UV sphere of radius `r`: `2 · segments · (rings − 1)` triangles.
fn uv_sphere(r: f32, rings: u32, segments: u32) -> TriMesh {
    let mut vertices = vec![[0.0, 0.0, r]];
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            vertices.push([
                r * theta.sin() * phi.cos(),
                r * theta.sin() * phi.sin(),
                r * theta.cos(),
            ]);
        }
    }
    vertices.push([0.0, 0.0, -r]);
    let south = vertices.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        triangles.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b) = (ring(i, j), ring(i, j + 1));
            let (c, d) = (ring(i + 1, j), ring(i + 1, j + 1));
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
    }
    TriMesh::new(vertices, triangles).expect("valid sphere")
}

fn bench_render(c: &mut Criterion) {
    let mesh = uv_sphere(1.0, 64, 128);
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
    let mesh = uv_sphere(1.0, 64, 128);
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
