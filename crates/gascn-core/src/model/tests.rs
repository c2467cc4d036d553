use super::encoder::Encoder;
use super::gat::{Gat, GatConfig};
use super::graph::{knn_graph, masked_max};
use super::mlp::{Mlp, MlpConfig};
use super::*;
use crate::chamfer::tensor::completion_loss;
use std::collections::BTreeMap;
use tch::{nn::OptimizerConfig, nn::VarStore, Device, Kind, Tensor};

fn build(cfg: &ModelConfig, seed: u64) -> (VarStore, Gascn) {
    let vs = VarStore::new(Device::Cpu);
    let model = Gascn::new(&vs.root(), cfg, WeightInit::new(seed)).unwrap();
    (vs, model)
}

fn count(cfg: &ModelConfig) -> i64 {
    parameter_count(&build(cfg, 0).0)
}

fn cloud(b: i64, n: i64, seed: i64) -> Tensor {
    init::test_tensor(&[b, n, 3], seed as u64, false).to_kind(Kind::Float) - 0.5
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

#[test]
fn parameter_counts_match_the_papers() {
    let paper = count(&ModelConfig::paper()) as f64;
    assert!((paper / 9.60e6 - 1.0).abs() < 0.05, "paper: {paper}");
    assert_eq!(paper as i64, 9_585_159, "documented in ModelConfig::paper");
    let pcn = count(&ModelConfig::pcn()) as f64;
    assert!((pcn / 6.85e6 - 1.0).abs() < 0.02, "pcn: {pcn}");
    assert_eq!(pcn as i64, 6_861_059);
    assert_eq!(count(&ModelConfig::bottle()), 9_585_159);
    assert_eq!(count(&ModelConfig::small()), 528_295);
    assert_eq!(count(&ModelConfig::tiny()), 36_343);
}

#[test]
fn presets_and_serde() {
    for name in config::PRESETS {
        let cfg = ModelConfig::preset(name).unwrap();
        cfg.validate().unwrap();
        let json = serde_json::to_string(&cfg).unwrap();
        assert_eq!(serde_json::from_str::<ModelConfig>(&json).unwrap(), cfg);
    }
    assert!(ModelConfig::preset("huge").is_err());
    assert_eq!(ModelConfig::paper().fine_points(), 16_384);
    assert_eq!(ModelConfig::bottle().fine_points(), 9_216);
    assert_eq!(ModelConfig::small().fine_points(), 4_096);
    let pcn = serde_json::to_value(ModelConfig::pcn()).unwrap();
    assert_eq!(pcn["encoder"], "pointnet");
    assert_eq!(pcn["decoder"], "folding");
    assert_eq!(
        serde_json::to_value(ModelConfig::paper()).unwrap()["decoder"],
        "adaptive-grid"
    );
    assert_eq!(
        serde_json::to_value(ModelConfig::paper()).unwrap()["encoder"],
        "gat"
    );
    let bad = [
        ModelConfig {
            k: 0,
            ..ModelConfig::tiny()
        },
        ModelConfig {
            coarse: 4,
            ..ModelConfig::tiny()
        },
        ModelConfig {
            grid_size: 0,
            ..ModelConfig::tiny()
        },
        ModelConfig {
            gat_layers: 0,
            ..ModelConfig::tiny()
        },
        ModelConfig {
            c_map: vec![],
            ..ModelConfig::tiny()
        },
        ModelConfig {
            latent: 0,
            ..ModelConfig::tiny()
        },
    ];
    for cfg in bad {
        assert!(
            matches!(cfg.validate(), Err(Error::InvalidArgument { .. })),
            "{cfg:?}"
        );
        let vs = VarStore::new(Device::Cpu);
        assert!(Gascn::new(&vs.root(), &cfg, WeightInit::default()).is_err());
    }
}

#[test]
fn layer_shapes() {
    let vs = VarStore::new(Device::Cpu);
    let x = cloud(2, 30, 1);
    let mlp = Mlp::new(
        vs.root() / "m",
        &MlpConfig::new(3, &[8, 5], true, 0.2),
        WeightInit::default(),
    );
    assert_eq!(mlp.forward(&x).unwrap().size(), [2, 30, 5]);
    assert_eq!(mlp.out_dim(), 5);
    let graph = knn_graph(&x, &[30, 30], 6).unwrap();
    assert_eq!(graph.indices.size(), [2, 30, 7]);
    // Column 0 is the point itself.
    let own = Tensor::arange(30, (Kind::Int64, Device::Cpu)).view([1, 30]);
    assert!(
        graph
            .indices
            .select(2, 0)
            .eq_tensor(&own)
            .all()
            .int64_value(&[])
            == 1
    );
    let gat = Gat::new(
        vs.root() / "g",
        &GatConfig {
            in_dim: 3,
            out_dim: 12,
            negative_slope: 0.2,
        },
        WeightInit::default(),
    );
    let (h, alpha) = gat.forward_with_attention(&x, &graph).unwrap();
    assert_eq!(h.size(), [2, 30, 12]);
    assert_eq!(alpha.size(), [2, 30, 7]);
    assert_eq!(masked_max(&h, None).unwrap().size(), [2, 12]);

    let (_vs, model) = build(&ModelConfig::tiny(), 0);
    let out = model.forward(&cloud(3, 50, 2), None).unwrap();
    assert_eq!(
        model.encode(&cloud(3, 50, 2), None).unwrap().size(),
        [3, 64]
    );
    assert_eq!(out.coarse.size(), [3, 32, 3]);
    assert_eq!(out.normals.as_ref().unwrap().size(), [3, 32, 3]);
    assert_eq!(out.sigma.as_ref().unwrap().size(), [3, 32]);
    assert_eq!(out.dense.as_ref().unwrap().size(), [3, 128, 3]);
    assert_eq!(out.fine.size(), [3, 128, 3]);
    // Stacked GAT layers.
    let (_vs, deep) = build(
        &ModelConfig {
            gat_layers: 3,
            ..ModelConfig::tiny()
        },
        0,
    );
    assert_eq!(
        deep.forward(&cloud(1, 20, 3), None).unwrap().fine.size(),
        [1, 128, 3]
    );
}

#[test]
fn attention_sums_to_one_per_neighbourhood() {
    let (_vs, model) = build(&ModelConfig::tiny(), 0);
    let Encoder::Gat(enc) = &model.encoder else {
        panic!("gat encoder")
    };
    let x = cloud(2, 40, 4);
    let graph = enc.graph(&x, &[40, 40]).unwrap();
    let alpha = enc.attention(&x, &graph).unwrap();
    assert_eq!(alpha.size(), [2, 40, 9]);
    let sums = alpha.sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
    assert!(max_abs_diff(&sums, &sums.ones_like()) < 1e-6);
    assert!(alpha.min().double_value(&[]) > 0.0);
}

#[test]
fn normals_are_unit_and_dense_points_lie_on_their_patch() {
    let cfg = ModelConfig::tiny();
    let (_vs, model) = build(&cfg, 3);
    let out = model.forward(&cloud(2, 60, 5), None).unwrap();
    let normals = out.normals.unwrap();
    let len = normals.norm_scalaropt_dim(2.0, [-1i64].as_slice(), false);
    assert!(max_abs_diff(&len, &len.ones_like()) < 1e-5);
    let sigma = out.sigma.unwrap();
    assert!(sigma.min().double_value(&[]) > 0.0);
    let gg = (cfg.grid_size * cfg.grid_size) as i64;
    let rep = |t: &Tensor| t.repeat_interleave_self_int(gg, 1, None);
    let rel = out.dense.unwrap() - rep(&out.coarse); // [B, F, 3]
                                                     // Orthogonal to the normal: the patch is the z = 0 grid rotated onto n.
    let along = (&rel * rep(&normals)).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
    assert!(along.abs().max().double_value(&[]) < 1e-5);
    // Within σ·side of the coarse point (the corner is at σ·l/√2).
    let dist = rel.norm_scalaropt_dim(2.0, [-1i64].as_slice(), false);
    let bound = rep(&sigma.unsqueeze(-1)).squeeze_dim(-1) * f64::from(cfg.grid_side);
    assert!((dist - bound).max().double_value(&[]) <= 1e-6);
}

#[test]
fn padding_does_not_change_any_cloud() {
    for cfg in [
        ModelConfig::tiny(),
        ModelConfig {
            encoder: EncoderKind::PointNet,
            ..ModelConfig::tiny()
        },
    ] {
        let (_vs, model) = build(&cfg, 11);
        let a = cloud(1, 50, 6);
        let b = cloud(1, 23, 7);
        let garbage = Tensor::full([1, 27, 3], 1e3, (Kind::Float, Device::Cpu));
        let _ = garbage.narrow(1, 0, 3).fill_(f64::NAN);
        let batch = Tensor::cat(&[a.shallow_clone(), Tensor::cat(&[&b, &garbage], 1)], 0);
        let both = model.forward(&batch, Some(&[50, 23])).unwrap();
        let alone_a = model.forward(&a, None).unwrap();
        let alone_b = model.forward(&b, None).unwrap();
        for (i, alone) in [(0, alone_a), (1, alone_b)] {
            let got = |t: &Tensor| t.narrow(0, i, 1);
            assert!(max_abs_diff(&got(&both.coarse), &alone.coarse) < 1e-5);
            assert!(max_abs_diff(&got(&both.fine), &alone.fine) < 1e-5);
            if let (Some(s), Some(t)) = (&both.sigma, &alone.sigma) {
                let d = max_abs_diff(&got(s), t);
                assert!(
                    d < 1e-5 * t.abs().max().double_value(&[]).max(1.0),
                    "{d} {t}"
                );
            }
        }
        assert!(both.fine.isfinite().all().int64_value(&[]) == 1);
    }
}

#[test]
fn short_clouds_and_bad_inputs_are_errors() {
    let (_vs, model) = build(&ModelConfig::tiny(), 0); // k = 8: needs 9 points
    let e = model.forward(&cloud(1, 8, 1), None).unwrap_err();
    assert!(
        matches!(
            e,
            Error::InvalidArgument {
                name: "lengths",
                ..
            }
        ),
        "{e}"
    );
    assert!(model.forward(&cloud(1, 9, 1), None).is_ok());
    let x = cloud(2, 20, 1);
    assert!(matches!(
        model.forward(&x, Some(&[20, 5])),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        model.forward(&x, Some(&[20])),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        model.forward(&x, Some(&[20, 21])),
        Err(Error::InvalidArgument { .. })
    ));
    let flat = Tensor::zeros([2, 20, 2], (Kind::Float, Device::Cpu));
    assert!(matches!(
        model.forward(&flat, None),
        Err(Error::Shape { .. })
    ));
    // Non-float input is converted.
    assert!(model.forward(&x.to_kind(Kind::Double), None).is_ok());
}

#[test]
fn ablation_switches_change_the_architecture() {
    let names = |cfg: &ModelConfig| -> Vec<String> {
        let mut v: Vec<String> = build(cfg, 0).0.variables().into_keys().collect();
        v.sort();
        v
    };
    let paper = names(&ModelConfig::tiny());
    assert!(paper.iter().any(|n| n.starts_with("encoder.gat.0.")));
    assert!(paper.iter().any(|n| n.starts_with("decoder.phi2.")));
    assert!(paper.iter().any(|n| n.starts_with("decoder.phi_sigma.")));

    let folding_cfg = ModelConfig {
        decoder: DecoderKind::Folding,
        ..ModelConfig::tiny()
    };
    let folding = names(&folding_cfg);
    assert!(folding.iter().any(|n| n.starts_with("decoder.folding.")));
    assert!(!folding
        .iter()
        .any(|n| n.contains("phi") || n.contains("refine")));
    let (_vs, model) = build(&folding_cfg, 0);
    let out = model.forward(&cloud(2, 30, 1), None).unwrap();
    assert!(out.normals.is_none() && out.sigma.is_none() && out.dense.is_none());
    assert_eq!(out.fine.size(), [2, 128, 3]);

    let pointnet_cfg = ModelConfig {
        encoder: EncoderKind::PointNet,
        ..ModelConfig::tiny()
    };
    let pointnet = names(&pointnet_cfg);
    assert!(!pointnet.iter().any(|n| n.contains("gat")));
    assert!(pointnet.iter().any(|n| n.starts_with("encoder.first.")));
    // PointNet needs no graph, so even a 3-point cloud goes through.
    let (_vs, model) = build(&pointnet_cfg, 0);
    assert_eq!(
        model.forward(&cloud(1, 3, 1), None).unwrap().fine.size(),
        [1, 128, 3]
    );

    let (vs, _) = build(&ModelConfig::paper(), 0);
    let parts = parameter_breakdown(&vs, 1);
    assert_eq!(parts.keys().collect::<Vec<_>>(), ["decoder", "encoder"]);
    assert_eq!(parts.values().sum::<i64>(), parameter_count(&vs));
}

#[test]
fn init_is_deterministic_and_gradients_reach_every_module() {
    let cfg = ModelConfig::tiny();
    let x = cloud(2, 30, 9);
    let (vs, a) = build(&cfg, 5);
    let (_vs2, b) = build(&cfg, 5);
    let (fa, fb) = (
        a.forward(&x, None).unwrap().fine,
        b.forward(&x, None).unwrap().fine,
    );
    assert!(fa.equal(&fb));
    let out = a.forward(&x, None).unwrap();
    (out.fine.sum(Kind::Float) + out.coarse.sum(Kind::Float)).backward();
    for (name, t) in vs.variables() {
        let g = t.grad();
        assert!(g.defined(), "{name}: no gradient");
        assert!(
            g.abs().sum(Kind::Float).double_value(&[]) > 0.0,
            "{name}: zero gradient"
        );
    }
}

/// A partial view (one half) of a sphere and the full sphere.
fn sphere_batch() -> (Tensor, Tensor) {
    let g = init::test_tensor(&[2, 256, 3], 21, true).to_kind(Kind::Float);
    let gt = &g / g.norm_scalaropt_dim(2.0, [-1i64].as_slice(), true) * 0.4;
    let radius = Tensor::from_slice(&[1.0f32, 0.6]).view([2, 1, 1]);
    let gt = gt * radius;
    let (_, order) = gt.select(2, 0).sort(1, false);
    let idx = order
        .narrow(1, 0, 128)
        .unsqueeze(-1)
        .expand([2, 128, 3], false);
    (gt.gather(1, &idx, false), gt)
}

#[test]
fn tiny_model_overfits_one_batch() {
    for cfg in [
        ModelConfig::tiny(),
        ModelConfig {
            encoder: EncoderKind::PointNet,
            decoder: DecoderKind::Folding,
            ..ModelConfig::tiny()
        },
    ] {
        let (vs, model) = build(&cfg, 1);
        let (partial, gt) = sphere_batch();
        let mut opt = tch::nn::Adam::default().build(&vs, 3e-3).unwrap();
        let mut losses = Vec::new();
        for _ in 0..100 {
            let out = model.forward(&partial, None).unwrap();
            let loss = completion_loss(&out.coarse, &out.fine, &gt, 1.0).unwrap();
            opt.backward_step(&loss);
            losses.push(loss.double_value(&[]));
        }
        let (first, last) = (losses[0], *losses.last().unwrap());
        assert!(first / last > 3.0, "{:?}: {first} -> {last}", cfg.decoder);
    }
}

#[test]
fn checkpoint_round_trip_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.safetensors");
    let cfg = ModelConfig::tiny();
    let (vs, model) = build(&cfg, 4);
    let extra = BTreeMap::from([("epoch".to_string(), "3".to_string())]);
    save_checkpoint(&path, &vs, &cfg, &extra).unwrap();
    let (vs2, cfg2, model2) = load_checkpoint(&path, Device::Cpu).unwrap();
    assert_eq!(cfg2, cfg);
    assert_eq!(parameter_count(&vs2), parameter_count(&vs));
    let x = cloud(2, 30, 3);
    let (a, b) = (
        model.forward(&x, None).unwrap(),
        model2.forward(&x, None).unwrap(),
    );
    assert!(a.fine.equal(&b.fine) && a.coarse.equal(&b.coarse));
    let meta = checkpoint::read_metadata(&path).unwrap();
    assert_eq!(meta["epoch"], "3");
    assert!(meta.contains_key(checkpoint::CONFIG_KEY));
    // Reserved keys are refused.
    let reserved = BTreeMap::from([("gascn.config".to_string(), String::new())]);
    assert!(save_checkpoint(&path, &vs, &cfg, &reserved).is_err());

    // Truncated, garbage and mismatched files are Format errors that name the file.
    let bytes = std::fs::read(&path).unwrap();
    let bad_path = dir.path().join("bad.safetensors");
    for bad in [
        &bytes[..bytes.len() - 10],
        &bytes[..100],
        &bytes[..4],
        b"not a checkpoint at all",
    ] {
        std::fs::write(&bad_path, bad).unwrap();
        let e = load_checkpoint(&bad_path, Device::Cpu).unwrap_err();
        assert!(matches!(e, Error::Format { .. }), "{e}");
        assert!(e.to_string().contains("bad.safetensors"), "{e}");
    }
    let other = ModelConfig {
        gcn_dim: 8,
        ..cfg.clone()
    };
    save_checkpoint(&bad_path, &vs, &other, &BTreeMap::new()).unwrap();
    let e = load_checkpoint(&bad_path, Device::Cpu).unwrap_err();
    assert!(
        matches!(e, Error::Format { .. }) && e.to_string().contains("shape"),
        "{e}"
    );
    let e = load_checkpoint(dir.path().join("missing.safetensors"), Device::Cpu).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
}

#[test]
fn bf16_forward_is_close_to_fp32_for_every_variant() {
    for (enc, dec) in [
        (EncoderKind::Gat, DecoderKind::AdaptiveGrid),
        (EncoderKind::PointNet, DecoderKind::Folding),
    ] {
        let cfg = ModelConfig {
            encoder: enc,
            decoder: dec,
            ..ModelConfig::tiny()
        };
        let (_vs, mut model) = build(&cfg, 3);
        let x = cloud(2, 96, 4);
        let exact = tch::no_grad(|| model.forward(&x, None)).unwrap();
        model.set_precision(Precision::Bf16);
        let approx = tch::no_grad(|| model.forward(&x, None)).unwrap();
        // Outputs are fp32 (the loss sees fp32), and the scope did not leak out of forward.
        assert_eq!(approx.fine.kind(), Kind::Float);
        assert_eq!(Precision::current(), Precision::Fp32);
        let scale = exact.fine.abs().max().double_value(&[]);
        let err = max_abs_diff(&exact.fine, &approx.fine) / scale;
        // bf16 keeps 8 mantissa bits (~0.4 % per rounding); a few layers compound it.
        assert!(err < 0.05, "{enc:?}/{dec:?}: relative error {err}");
        assert!(err > 0.0, "bf16 changed nothing: the switch is not wired");
        if let Some(n) = &approx.normals {
            let len = n.norm_scalaropt_dim(2, [-1], false);
            assert!(
                max_abs_diff(&len, &len.ones_like()) < 1e-5,
                "normals stay unit in fp32"
            );
        }
        // Frozen for inference, the weights are cast once: the same outputs, bit for bit.
        model.freeze_for_inference().unwrap();
        let frozen = tch::no_grad(|| model.forward(&x, None)).unwrap();
        assert_eq!(
            max_abs_diff(&frozen.fine, &approx.fine),
            0.0,
            "{enc:?}/{dec:?}"
        );
        assert_eq!(max_abs_diff(&frozen.coarse, &approx.coarse), 0.0);
    }
}

#[test]
fn averaged_checkpoints_are_the_weighted_mean_of_each_variable() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::tiny();
    let paths: Vec<_> = (0..3u64)
        .map(|seed| {
            let (vs, _) = build(&cfg, 10 + seed);
            let p = dir.path().join(format!("{seed}.safetensors"));
            save_checkpoint(&p, &vs, &cfg, &BTreeMap::new()).unwrap();
            p
        })
        .collect();
    let loaded: Vec<_> = paths
        .iter()
        .map(|p| load_checkpoint(p, Device::Cpu).unwrap().0.variables())
        .collect();
    let w = [1.0, 2.0, 1.0];
    let (vs, got_cfg, model) =
        checkpoint::average_checkpoints(&paths, Some(&w), Device::Cpu).unwrap();
    assert_eq!(got_cfg, cfg);
    for (name, t) in vs.variables() {
        let want =
            (&loaded[0][&name] * 0.25) + (&loaded[1][&name] * 0.5) + (&loaded[2][&name] * 0.25);
        assert!(t.allclose(&want, 1e-6, 1e-7, false), "{name}");
    }
    // The averaged network runs, and one checkpoint averages to itself.
    let x = cloud(1, 30, 5);
    assert!(model.forward(&x, None).is_ok());
    let (one, _, _) = checkpoint::average_checkpoints(&paths[..1], None, Device::Cpu).unwrap();
    for (name, t) in one.variables() {
        assert!(t.equal(&loaded[0][&name]), "{name}");
    }
    // Mismatches are errors naming the problem.
    let other_cfg = ModelConfig::small();
    let (ovs, _) = build(&other_cfg, 1);
    let other = dir.path().join("other.safetensors");
    save_checkpoint(&other, &ovs, &other_cfg, &BTreeMap::new()).unwrap();
    let err = checkpoint::average_checkpoints(&[&paths[0], &other], None, Device::Cpu)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("other.safetensors") && err.contains("another network"),
        "{err}"
    );
    let none: [&std::path::Path; 0] = [];
    assert!(checkpoint::average_checkpoints(&none, None, Device::Cpu).is_err());
    assert!(checkpoint::average_checkpoints(&paths, Some(&[1.0]), Device::Cpu).is_err());
    assert!(checkpoint::average_checkpoints(&paths, Some(&[0.0, 0.0, 0.0]), Device::Cpu).is_err());
    assert!(checkpoint::average_checkpoints(&paths, Some(&[1.0, -1.0, 1.0]), Device::Cpu).is_err());
}
