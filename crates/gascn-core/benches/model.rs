//! Forward and forward+backward timings of the network on the CPU, in fp32 and in bf16
//! (see `gascn_core::model::precision`): `small` at batch 8 with 2,048-point inputs (a
//! training step's network part), `paper` forward at batch 1 (single-cloud inference) and
//! forward+backward at batch 4 (the paper's training batch); and `paper` bf16 forward at
//! batch 1 after [`Gascn::freeze_for_inference`] (weights cast once, as `Completer` does) beside
//! the per-call casts of the rows before it.
//!
//! `cargo bench -p gascn-core --bench model`

use criterion::{criterion_group, criterion_main, Criterion};
use gascn_core::chamfer::tensor::completion_loss;
use gascn_core::model::{Gascn, ModelConfig, Precision, WeightInit};
use tch::{nn::VarStore, Device, Kind, Tensor};

fn setup(cfg: &ModelConfig, b: i64, n: i64) -> (VarStore, Gascn, Tensor) {
    tch::manual_seed(0);
    let vs = VarStore::new(Device::Cpu);
    let model = Gascn::new(&vs.root(), cfg, WeightInit::default()).expect("valid preset");
    let x = Tensor::rand([b, n, 3], (Kind::Float, Device::Cpu)) - 0.5;
    (vs, model, x)
}

fn step(model: &Gascn, x: &Tensor, gt: &Tensor) {
    let out = model.forward(x, None).expect("forward");
    // The loss is computed in fp32 whatever the network's precision: its outputs are fp32.
    let loss = completion_loss(&out.coarse, &out.fine, gt, 1.0).expect("loss");
    loss.backward();
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    let (_vs, mut small, x) = setup(&ModelConfig::small(), 8, 2048);
    let gt = Tensor::rand([8, 4096, 3], (Kind::Float, Device::Cpu)) - 0.5;
    let (_vs, mut paper, x1) = setup(&ModelConfig::paper(), 1, 2048);
    let x4 = Tensor::rand([4, 2048, 3], (Kind::Float, Device::Cpu)) - 0.5;
    let gt4 = Tensor::rand([4, 16384, 3], (Kind::Float, Device::Cpu)) - 0.5;
    for p in [Precision::Fp32, Precision::Bf16] {
        small.set_precision(p);
        paper.set_precision(p);
        g.bench_function(format!("small forward b8 n2048 {p}"), |b| {
            b.iter(|| tch::no_grad(|| small.forward(&x, None).expect("forward")));
        });
        g.bench_function(format!("small forward+backward b8 n2048 {p}"), |b| {
            b.iter(|| step(&small, &x, &gt));
        });
        g.bench_function(format!("paper forward b1 n2048 {p}"), |b| {
            b.iter(|| tch::no_grad(|| paper.forward(&x1, None).expect("forward")));
        });
        g.bench_function(format!("paper forward+backward b4 n2048 {p}"), |b| {
            b.iter(|| step(&paper, &x4, &gt4));
        });
    }
    // `paper` is in bf16 here (the loop's last precision).
    paper.freeze_for_inference().expect("freeze");
    g.bench_function("paper forward b1 n2048 bf16 frozen", |b| {
        b.iter(|| tch::no_grad(|| paper.forward(&x1, None).expect("forward")));
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
