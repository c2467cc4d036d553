//! Forward and forward+backward timings of the network on the CPU:
//! `small` at batch 8 with 2,048-point inputs, `paper` forward at batch 1.
//!
//! `cargo bench -p gascn-core --bench model`

use criterion::{criterion_group, criterion_main, Criterion};
use gascn_core::chamfer::tensor::completion_loss;
use gascn_core::model::{Gascn, ModelConfig};
use tch::{nn::VarStore, Device, Kind, Tensor};

fn setup(cfg: &ModelConfig, b: i64, n: i64) -> (VarStore, Gascn, Tensor) {
    tch::manual_seed(0);
    let vs = VarStore::new(Device::Cpu);
    let model = Gascn::new(&vs.root(), cfg).expect("valid preset");
    let x = Tensor::rand([b, n, 3], (Kind::Float, Device::Cpu)) - 0.5;
    (vs, model, x)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    let (_vs, small, x) = setup(&ModelConfig::small(), 8, 2048);
    let gt = Tensor::rand([8, 4096, 3], (Kind::Float, Device::Cpu)) - 0.5;
    g.bench_function("small forward b8 n2048", |b| {
        b.iter(|| tch::no_grad(|| small.forward(&x, None).expect("forward")));
    });
    g.bench_function("small forward+backward b8 n2048", |b| {
        b.iter(|| {
            let out = small.forward(&x, None).expect("forward");
            let loss = completion_loss(&out.coarse, &out.fine, &gt, 1.0).expect("loss");
            loss.backward();
        });
    });
    let (_vs, paper, x1) = setup(&ModelConfig::paper(), 1, 2048);
    g.bench_function("paper forward b1 n2048", |b| {
        b.iter(|| tch::no_grad(|| paper.forward(&x1, None).expect("forward")));
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
