use super::*;
use crate::model::{save_checkpoint, WeightInit};
use std::collections::BTreeMap;

/// A tiny random network saved to a checkpoint, so tests do not depend on trained weights.
fn tiny_completer(options: CompleterOptions) -> (tempfile::TempDir, Completer) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.safetensors");
    let cfg = ModelConfig::tiny();
    let vs = nn::VarStore::new(Device::Cpu);
    Gascn::new(&vs.root(), &cfg, WeightInit::new(7)).unwrap();
    save_checkpoint(&path, &vs, &cfg, &BTreeMap::new()).unwrap();
    let c = Completer::from_checkpoint(&path, options).unwrap();
    (dir, c)
}

fn cpu() -> CompleterOptions {
    CompleterOptions {
        device: "cpu".into(),
        input_points: Some(256),
        ..CompleterOptions::default()
    }
}

/// A half sphere (what a camera sees of a ball) of radius `r` around `c`.
fn cap(n: usize, r: f32, c: Point3) -> Vec<Point3> {
    (0..n)
        .map(|i| {
            let t = (i as f32 + 0.5) / n as f32;
            let z = t; // upper hemisphere
            let phi = i as f32 * 2.399_963;
            let rho = (1.0 - z * z).sqrt();
            [
                c[0] + r * rho * phi.cos(),
                c[1] + r * rho * phi.sin(),
                c[2] + r * z,
            ]
        })
        .collect()
}

fn max_dist(a: &[Point3], b: &[Point3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (0..3).map(|d| (p[d] - q[d]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max)
}

#[test]
fn sizes_and_normals() {
    let (_d, c) = tiny_completer(cpu());
    let out = c.complete(&cap(300, 0.05, [0.1, 0.2, 0.3])).unwrap();
    let cfg = ModelConfig::tiny();
    assert_eq!(out.coarse.len(), cfg.coarse as usize);
    assert_eq!(out.fine.len(), cfg.fine_points() as usize);
    assert_eq!(out.input_points, 300);
    let normals = out.normals.unwrap();
    assert_eq!(normals.len(), out.fine.len());
    for n in &normals {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-4, "{len}");
    }
    assert!(out.sigma.unwrap().iter().all(|s| *s > 0.0));
}

#[test]
fn output_follows_the_input_units_and_position() {
    // complete(k·p + t) = k·complete(p) + t: the normalisation is undone exactly.
    let (_d, c) = tiny_completer(cpu());
    let base = cap(400, 1.0, [0.0; 3]);
    let (k, t) = (0.07_f32, [1.5_f32, -2.0, 0.25]);
    let moved: Vec<Point3> = base
        .iter()
        .map(|p| [0, 1, 2].map(|d| k * p[d] + t[d]))
        .collect();
    let a = c.complete(&base).unwrap();
    let b = c.complete(&moved).unwrap();
    let expect: Vec<Point3> = a
        .fine
        .iter()
        .map(|p| [0, 1, 2].map(|d| k * p[d] + t[d]))
        .collect();
    assert!(
        max_dist(&b.fine, &expect) < 1e-4,
        "{}",
        max_dist(&b.fine, &expect)
    );
    let (sa, sb) = (a.sigma.unwrap(), b.sigma.unwrap());
    for (x, y) in sa.iter().zip(&sb) {
        assert!(
            (x * k - y).abs() <= 1e-4 * y.abs().max(1e-3),
            "σ is in input units"
        );
    }
    // Normals do not change under scaling and translation.
    assert!(max_dist(&a.normals.unwrap(), &b.normals.unwrap()) < 1e-4);
}

#[test]
fn the_up_option_rotates_in_and_out() {
    // A scan whose up is +y completes like the z-up scan, rotated.
    let (_d, c_z) = tiny_completer(cpu());
    let (_d2, c_y) = tiny_completer(CompleterOptions {
        up: Some([0.0, 2.0, 0.0]),
        ..cpu()
    });
    let base = cap(400, 0.1, [0.0, 0.0, 0.5]);
    // The rotation taking +z to +y: (x, y, z) → (x, z, −y).
    let to_y = |p: Point3| [p[0], p[2], -p[1]];
    let turned: Vec<Point3> = base.iter().map(|&p| to_y(p)).collect();
    let a = c_z.complete(&base).unwrap();
    let b = c_y.complete(&turned).unwrap();
    let expect: Vec<Point3> = a.fine.iter().map(|&p| to_y(p)).collect();
    assert!(
        max_dist(&b.fine, &expect) < 1e-4,
        "{}",
        max_dist(&b.fine, &expect)
    );
    let na: Vec<Point3> = a.normals.unwrap().into_iter().map(to_y).collect();
    assert!(max_dist(&b.normals.unwrap(), &na) < 1e-4);
    // Antiparallel up (upside-down scan) works too, and a zero up is refused.
    let flip = CompleterOptions {
        up: Some([0.0, 0.0, -1.0]),
        ..cpu()
    };
    assert!(tiny_completer(flip).1.complete(&base).is_ok());
    let bad = CompleterOptions {
        up: Some([0.0; 3]),
        ..cpu()
    };
    assert!(Completer::default_model(bad).is_err());
}

#[test]
fn batch_equals_single_and_isolates_bad_clouds() {
    let (_d, c) = tiny_completer(CompleterOptions {
        batch_size: 2,
        ..cpu()
    });
    let a = cap(300, 0.05, [0.0; 3]);
    let b = cap(500, 0.2, [1.0, 0.0, 0.0]);
    let few = cap(3, 0.1, [0.0; 3]);
    let nan = vec![[f32::NAN, 0.0, 0.0]; 50];
    let d = cap(120, 1.0, [0.0, 0.0, -3.0]);
    let results = c.complete_batch(&[&a, &few, &b, &nan, &d]);
    assert_eq!(results.len(), 5);
    assert!(matches!(results[1], Err(Error::InvalidArgument { .. })));
    assert!(matches!(results[3], Err(Error::NonFinite { .. })));
    for (cloud, r) in [(&a, &results[0]), (&b, &results[2]), (&d, &results[4])] {
        let single = c.complete(cloud).unwrap();
        let batched = r.as_ref().unwrap();
        assert!(max_dist(&single.fine, &batched.fine) < 1e-4);
        assert_eq!(batched.input_points, cloud.len());
    }
}

#[test]
fn unresampled_clouds_of_different_sizes_batch_by_padding() {
    let (_d, c) = tiny_completer(CompleterOptions {
        input_points: None,
        ..cpu()
    });
    let a = cap(100, 0.05, [0.0; 3]);
    let b = cap(333, 0.05, [0.0; 3]);
    let r = c.complete_batch(&[&a, &b]);
    for (cloud, res) in [(&a, &r[0]), (&b, &r[1])] {
        let single = c.complete(cloud).unwrap();
        assert!(max_dist(&single.fine, &res.as_ref().unwrap().fine) < 1e-4);
    }
}

#[test]
fn bad_input_and_options_are_errors() {
    let (_d, c) = tiny_completer(cpu());
    assert!(matches!(c.complete(&[]), Err(Error::EmptyCloud { .. })));
    assert!(matches!(
        c.complete(&vec![[0.5; 3]; 64]),
        Err(Error::InvalidArgument { .. })
    ));
    let zero_batch = CompleterOptions {
        batch_size: 0,
        ..cpu()
    };
    assert!(Completer::default_model(zero_batch).is_err());
    let dev = CompleterOptions {
        device: "tpu".into(),
        ..cpu()
    };
    assert!(Completer::default_model(dev).is_err());
    let missing = Completer::from_checkpoint("/no/such.safetensors", cpu()).unwrap_err();
    assert!(
        missing.to_string().contains("/no/such.safetensors"),
        "{missing}"
    );
}

#[test]
fn is_shareable_across_threads() {
    fn assert_sync<T: Send + Sync>() {}
    assert_sync::<Completer>();
    let (_d, c) = tiny_completer(cpu());
    let cloud = cap(300, 0.05, [0.0; 3]);
    let want = c.complete(&cloud).unwrap();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..3)
            .map(|_| s.spawn(|| c.complete(&cloud).unwrap()))
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap().fine, want.fine);
        }
    });
}

#[test]
fn the_default_model_loads_and_completes() {
    let c = Completer::default_model(cpu()).unwrap();
    assert_eq!(c.name(), DEFAULT_MODEL_NAME);
    let meta = Completer::default_model_metadata().unwrap();
    assert!(meta.contains_key(crate::model::checkpoint::CONFIG_KEY));
    let cloud = cap(1500, 0.04, [0.3, 0.1, 0.8]);
    let out = c.complete(&cloud).unwrap();
    assert_eq!(out.fine.len(), c.config().fine_points() as usize);
    // A completion of a 4 cm ball stays near it (the model is trained; this catches a frame
    // bug that would put the output at the origin or in normalized units).
    let mean: Vec<f32> = (0..3)
        .map(|d| out.fine.iter().map(|p| p[d]).sum::<f32>() / out.fine.len() as f32)
        .collect();
    assert!(
        (mean[0] - 0.3).abs() < 0.05 && (mean[1] - 0.1).abs() < 0.05,
        "{mean:?}"
    );
    assert!((mean[2] - 0.8).abs() < 0.08, "{mean:?}");
}

/// The float64 cloud `p + offset`.
fn shifted(points: &[Point3], offset: Point3d) -> Vec<Point3d> {
    points
        .iter()
        .map(|p| [0, 1, 2].map(|d| f64::from(p[d]) + offset[d]))
        .collect()
}

#[test]
fn far_from_the_origin_float64_keeps_full_precision() {
    // A scan at UTM-like coordinates completes to the same shape as at the origin, moved by
    // the offset: the centre is subtracted (and added back) in float64. In float32 the points
    // would sit on a 0.0625 grid at 1e6 and a 1.0 grid at 1e7.
    for up in [None, Some([0.1, -1.0, 0.2])] {
        let (_d, c) = tiny_completer(CompleterOptions { up, ..cpu() });
        let base = cap(400, 0.05, [0.01, -0.02, 0.03]);
        let at_origin = c.complete(&base).unwrap();
        for offset in [[1e6, -2e6, 3e5], [1e7, 1e7, -1e7]] {
            let far = shifted(&base, offset);
            let out = c.complete_f64(&far).unwrap();
            let fine = out.fine_f64.as_ref().expect("float64 in, float64 out");
            let coarse = out.coarse_f64.as_ref().expect("float64 coarse");
            let worst = |got: &[Point3d], want: &[Point3]| {
                got.iter()
                    .zip(want)
                    .flat_map(|(g, w)| {
                        (0..3).map(move |d| (g[d] - offset[d] - f64::from(w[d])).abs())
                    })
                    .fold(0.0, f64::max)
            };
            // The object is 0.1 across; float32 arithmetic here is good to ~1e-8 of that.
            assert!(
                worst(fine, &at_origin.fine) < 1e-6,
                "fine {} at {offset:?}",
                worst(fine, &at_origin.fine)
            );
            assert!(
                worst(coarse, &at_origin.coarse) < 1e-6,
                "coarse at {offset:?}"
            );
            assert_eq!(out.fine, round_points(fine));
            // Normals are float32 unit vectors either way (with `up`, the rotated offset
            // may flip a last bit of the network's input).
            let (n_far, n_here) = (out.normals.unwrap(), at_origin.normals.clone().unwrap());
            assert!(max_dist(&n_far, &n_here) < 1e-4);
            assert_eq!(
                out.sigma.as_ref().map(Vec::len),
                at_origin.sigma.as_ref().map(Vec::len)
            );
        }
    }
}

#[test]
fn float32_input_gives_a_float32_completion_and_batches_mix() {
    let (_d, c) = tiny_completer(cpu());
    let base = cap(300, 0.05, [0.0; 3]);
    let single = c.complete(&base).unwrap();
    assert!(single.fine_f64.is_none() && single.coarse_f64.is_none());
    let far = shifted(&base, [1e6, 0.0, 0.0]);
    let mixed = c.complete_batch_coords(&[Coords::F32(&base), Coords::F64(&far)]);
    let (a, b) = (mixed[0].as_ref().unwrap(), mixed[1].as_ref().unwrap());
    assert!(a.fine_f64.is_none() && b.fine_f64.is_some());
    // Equal up to the rounding of the batched arithmetic.
    assert!(max_dist(&a.fine, &single.fine) < 1e-5);
    let far_single = c.complete_f64(&far).unwrap();
    let (x, y) = (
        b.fine_f64.as_ref().unwrap(),
        far_single.fine_f64.as_ref().unwrap(),
    );
    let worst = x
        .iter()
        .zip(y)
        .flat_map(|(p, q)| (0..3).map(move |d| (p[d] - q[d]).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn the_scan_is_kept_by_default_at_the_same_size_with_its_exact_coordinates() {
    let options = CompleterOptions {
        device: "cpu".into(),
        ..CompleterOptions::default()
    };
    assert!(options.keep_input, "the default");
    let kept = Completer::default_model(options.clone()).unwrap();
    let raw = Completer::default_model(CompleterOptions {
        keep_input: false,
        ..options
    })
    .unwrap();
    // A ball's visible cap far from the origin, in float64: observed points must come back
    // as given, not through the f32 model frame.
    let local = cap(1500, 0.04, [0.0, 0.0, 0.04]);
    let far: Vec<Point3d> = local
        .iter()
        .map(|p| {
            [
                f64::from(p[0]) + 1e6,
                f64::from(p[1]) - 2e6,
                f64::from(p[2]) + 0.5,
            ]
        })
        .collect();
    let a = raw.complete_f64(&far).unwrap();
    let b = kept.complete_f64(&far).unwrap();
    assert_eq!(a.observed, 0);
    assert_eq!(b.fine.len(), a.fine.len());
    assert_eq!(b.normals.as_ref().unwrap().len(), b.fine.len());
    assert!(
        b.observed > 100 && b.observed < b.fine.len(),
        "{} observed",
        b.observed
    );
    let exact = b.fine_f64.as_ref().unwrap();
    let given: std::collections::HashSet<[u64; 3]> =
        far.iter().map(|p| p.map(f64::to_bits)).collect();
    let tail = &exact[exact.len() - b.observed..];
    assert!(tail.iter().all(|p| given.contains(&p.map(f64::to_bits))));
    // The predicted part is the raw output's points that the scan does not cover.
    let raw_exact: std::collections::HashSet<[u64; 3]> = a
        .fine_f64
        .as_ref()
        .unwrap()
        .iter()
        .map(|p| p.map(f64::to_bits))
        .collect();
    assert!(exact[..exact.len() - b.observed]
        .iter()
        .all(|p| raw_exact.contains(&p.map(f64::to_bits))));
}

/// A camera beside a ball's upper cap at the height of its equator saw empty space below the
/// equator (the cap's silhouette is its upper half): the completion's lower half, which the
/// network predicts without the camera, is carved and its slots go to the scan.
#[test]
fn a_known_camera_carves_what_it_saw_to_be_empty() {
    let c = Completer::default_model(cpu()).unwrap();
    let centre = [0.0, 0.0, 0.04];
    let scan = cap(1500, 0.04, centre);
    let camera = Some([0.3, 0.0, 0.04]);
    let plain = c.complete_seen_from(Coords::F32(&scan), None).unwrap();
    let seen = c.complete_seen_from(Coords::F32(&scan), camera).unwrap();
    assert_eq!(plain, c.complete(&scan).unwrap(), "no camera: complete");
    assert_eq!(seen.fine.len(), plain.fine.len());
    assert!(seen.observed > plain.observed);
    let below = |done: &Completion| {
        let predicted = &done.fine[..done.fine.len() - done.observed];
        predicted
            .iter()
            .filter(|p| p[2] < centre[2] - 0.008)
            .count() as f64
            / predicted.len() as f64
    };
    assert!(below(&plain) > 0.2, "{}", below(&plain));
    assert!(below(&seen) < 0.05, "{}", below(&seen));
    // The batch gives each cloud its own camera; a wrong count fails every cloud.
    let both =
        c.complete_batch_seen_from(&[Coords::F32(&scan), Coords::F32(&scan)], &[None, camera]);
    let (first, second) = (both[0].as_ref().unwrap(), both[1].as_ref().unwrap());
    assert!(below(first) > 0.2 && below(second) < 0.05);
    assert!(second.observed > first.observed);
    assert!(c
        .complete_batch_seen_from(&[Coords::F32(&scan)], &[None, None])
        .iter()
        .all(Result::is_err));
    // Not the camera of this scan, not finite, or with the raw output: refused.
    let at_scan = Some([0.0, 0.0, 0.0665]);
    for bad in [at_scan, Some([f64::NAN, 0.0, 0.0])] {
        let err = c.complete_seen_from(Coords::F32(&scan), bad).unwrap_err();
        assert!(err.to_string().contains("camera"), "{err}");
    }
    let raw = Completer::default_model(CompleterOptions {
        keep_input: false,
        ..cpu()
    })
    .unwrap();
    let err = raw
        .complete_seen_from(Coords::F32(&scan), camera)
        .unwrap_err();
    assert!(err.to_string().contains("keep_input"), "{err}");
}

#[test]
fn a_planar_scan_keeps_the_completion_on_its_footprint() {
    // A flat ring lying on a table (a scissors' finger ring, 4 cm across the outside, 2 cm
    // hole), seen from above: 1 mm returns.
    let mut scan = Vec::new();
    for i in -40..=40 {
        for j in -40..=40 {
            let (x, y) = (i as f32 * 0.001, j as f32 * 0.001);
            if (0.02..=0.04).contains(&x.hypot(y)) {
                scan.push([x, y, 0.004]);
            }
        }
    }
    // Off the footprint: farther from the ring, in its plane, than the rule's radius
    // (carve.rs: 6 median spacings, 6 mm, or 4 % of the diagonal, ~4.5 mm; a hair more for
    // f32 rounding).
    let off = |done: &Completion| {
        done.fine
            .iter()
            .filter(|p| {
                let r = p[0].hypot(p[1]);
                !(0.02 - 0.0061..=0.04 + 0.0061).contains(&r)
            })
            .count()
    };
    let c = Completer::default_model(cpu()).unwrap();
    let out = c.complete(&scan).unwrap();
    assert_eq!(out.fine.len(), c.config().fine_points() as usize);
    assert_eq!(off(&out), 0, "points off the ring's footprint");
    // The network's own output (no scan kept, nothing carved) fills the hole: what the
    // carving is for (the bundled model: 1,493 of 16,384 points).
    let raw = Completer::default_model(CompleterOptions {
        keep_input: false,
        ..cpu()
    })
    .unwrap()
    .complete(&scan)
    .unwrap();
    assert!(
        off(&raw) > 160,
        "{} raw points off the footprint",
        off(&raw)
    );
}
