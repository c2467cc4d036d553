use super::*;
use crate::Error;
use rand::{RngExt, SeedableRng};

fn cloud(n: usize, seed: u64) -> Vec<Point3> {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            [
                r.random::<f32>() - 0.5,
                r.random::<f32>() - 0.5,
                r.random::<f32>() - 0.5,
            ]
        })
        .collect()
}

fn jitter(p: &[Point3], s: f32, seed: u64) -> Vec<Point3> {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    p.iter()
        .map(|q| {
            [
                q[0] + s * (r.random::<f32>() - 0.5),
                q[1] + s * (r.random::<f32>() - 0.5),
                q[2],
            ]
        })
        .collect()
}

#[test]
fn matches_brute_force() {
    for (n, m, seed) in [(1, 1, 0), (1, 50, 1), (300, 2000, 2), (2048, 2048, 3)] {
        let gt = cloud(m, seed);
        let pred = jitter(&cloud(n, seed + 100), 0.01, seed);
        let fast = chamfer(&pred, &gt, DEFAULT_TAU).unwrap();
        let slow = chamfer_brute_force(&pred, &gt, DEFAULT_TAU);
        assert_eq!(fast.pred_to_gt.distances, slow.pred_to_gt.distances);
        assert_eq!(fast.gt_to_pred.distances, slow.gt_to_pred.distances);
        for (f, s) in [
            (fast.metrics.cd_l1, slow.metrics.cd_l1),
            (fast.metrics.cd_l2, slow.metrics.cd_l2),
        ] {
            assert!((f - s).abs() <= 1e-12 * s.abs().max(1e-30), "{f} vs {s}");
        }
        assert_eq!(fast.metrics.f_score, slow.metrics.f_score);
    }
}

#[test]
fn definitions_by_hand() {
    // a→B distances: 0 and 3; b→A distances: 0, 3 and 1.
    let a = [[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]];
    let b = [[0.0, 0.0, 0.0], [0.0, 6.0, 0.0], [1.0, 0.0, 0.0]];
    let m = metrics(&a, &b, 0.5).unwrap();
    assert!((m.cd_l1 - 0.5 * (1.5 + 4.0 / 3.0)).abs() < 1e-12);
    assert!((m.cd_l2 - (4.5 + 10.0 / 3.0)).abs() < 1e-12);
    assert!((m.precision - 0.5).abs() < 1e-12 && (m.recall - 1.0 / 3.0).abs() < 1e-12);
    assert!((m.f_score - 0.4).abs() < 1e-12);
    assert_eq!((m.n_pred, m.n_gt), (2, 3));
    // identical clouds
    let z = metrics(&b, &b, 0.01).unwrap();
    assert_eq!((z.cd_l1, z.cd_l2, z.f_score), (0.0, 0.0, 1.0));
    // nothing within tau
    assert_eq!(
        metrics(&a, &[[100.0, 0.0, 0.0]], 0.01).unwrap().f_score,
        0.0
    );
    // tau is strict: a distance of exactly tau does not count
    assert_eq!(
        metrics(&[[0.0, 0.0, 0.0]], &[[0.5, 0.0, 0.0]], 0.5)
            .unwrap()
            .f_score,
        0.0
    );
}

#[test]
fn batch_equals_pairs() {
    let (a, b, c) = (cloud(500, 1), cloud(800, 2), cloud(64, 3));
    let out = metrics_batch(&[(&a, &b), (&c, &a)], 0.05).unwrap();
    assert_eq!(out[0], metrics(&a, &b, 0.05).unwrap());
    assert_eq!(out[1], metrics(&c, &a, 0.05).unwrap());
}

#[test]
fn errors_not_panics() {
    let a = cloud(5, 1);
    assert!(matches!(
        chamfer(&[], &a, 0.01),
        Err(Error::EmptyCloud { .. })
    ));
    assert!(matches!(
        chamfer(&a, &[[f32::NAN, 0.0, 0.0]], 0.01),
        Err(Error::NonFinite { .. })
    ));
    for tau in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            chamfer(&a, &a, tau),
            Err(Error::InvalidArgument { name: "tau", .. })
        ));
    }
    let msg = metrics_batch(&[(&a, &a), (&a, &[])], 0.01)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("ground truth 1"), "{msg}");
}

#[test]
fn tensor_loss_matches_cpu_metrics_and_has_gradients() {
    use tch::{Kind, Tensor};
    let (a, b) = (cloud(400, 7), cloud(700, 8));
    let to_t = |p: &[Point3]| {
        Tensor::from_slice(&p.iter().flatten().copied().collect::<Vec<f32>>()).view([
            1,
            p.len() as i64,
            3,
        ])
    };
    let mut ta = to_t(&a).to_kind(Kind::Double).set_requires_grad(true);
    let tb = to_t(&b).to_kind(Kind::Double);
    let cpu = metrics(&a, &b, 0.01).unwrap();
    let l1 = tensor::cd_l1(&ta, &tb).unwrap().double_value(&[0]);
    let l2 = tensor::cd_l2(&ta, &tb).unwrap().double_value(&[0]);
    assert!(
        (l1 - cpu.cd_l1).abs() < 1e-9 * cpu.cd_l1,
        "{l1} vs {}",
        cpu.cd_l1
    );
    assert!(
        (l2 - cpu.cd_l2).abs() < 1e-9 * cpu.cd_l2,
        "{l2} vs {}",
        cpu.cd_l2
    );
    // exact duplicates (zero distances) must not produce NaN gradients
    let dup = ta.shallow_clone();
    let loss = tensor::completion_loss(&ta, &dup, &ta.detach(), 0.5).unwrap();
    loss.backward();
    let g = ta.grad();
    assert_eq!(g.isnan().any().int64_value(&[]), 0);
    ta.zero_grad();
    let loss = tensor::chamfer_loss(&ta, &tb).unwrap().sum(Kind::Double);
    loss.backward();
    assert!(ta.grad().abs().sum(Kind::Double).double_value(&[]) > 0.0);
    assert!(matches!(
        tensor::chamfer_loss(&ta.view([400, 3]), &tb),
        Err(Error::Shape { .. })
    ));
}
