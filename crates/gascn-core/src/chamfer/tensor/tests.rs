use super::*;
use rand::{RngExt, SeedableRng};

/// A random `[B, N, 3]` cloud in [-0.5, 0.5)³, as a leaf tensor of `kind`.
fn cloud(b: i64, n: i64, seed: u64, kind: Kind) -> Tensor {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let v: Vec<f64> = (0..b * n * 3).map(|_| r.random::<f64>() - 0.5).collect();
    Tensor::from_slice(&v).view([b, n, 3]).to_kind(kind)
}

/// Reference distances through the full `[B, N, M]` distance matrix and `min`.
fn reference(pred: &Tensor, gt: &Tensor, squared: bool) -> (Tensor, Tensor) {
    let mut d = Tensor::cdist(pred, gt, 2.0, Some(2));
    if squared {
        d = d.square();
    }
    (d.min_dim(2, false).0, d.min_dim(1, false).0)
}

/// Loss value and gradients w.r.t. both clouds of `sum_b mean d_ab + mean d_ba`.
fn loss_and_grads(
    pred: &Tensor,
    gt: &Tensor,
    dist: impl Fn(&Tensor, &Tensor) -> (Tensor, Tensor),
) -> (f64, Tensor, Tensor) {
    let p = pred.detach().set_requires_grad(true);
    let g = gt.detach().set_requires_grad(true);
    let (d_ab, d_ba) = dist(&p, &g);
    let loss = (d_ab.mean_dim(1, false, None::<Kind>) + d_ba.mean_dim(1, false, None::<Kind>))
        .sum(None::<Kind>);
    loss.backward();
    (loss.double_value(&[]), p.grad(), g.grad())
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a.to_kind(Kind::Double) - b.to_kind(Kind::Double))
        .abs()
        .max()
        .double_value(&[])
}

fn assert_no_nan(t: &Tensor) {
    assert_eq!(t.isnan().any().int64_value(&[]), 0, "NaN in {t:?}");
}

fn check_against_reference(pred: &Tensor, gt: &Tensor, tol: f64) {
    for squared in [false, true] {
        let (want, gp_want, gg_want) = loss_and_grads(pred, gt, |p, g| reference(p, g, squared));
        for search in [
            NeighbourSearch::Auto,
            NeighbourSearch::KdTree,
            NeighbourSearch::Brute,
        ] {
            let opts = DistanceOptions {
                search,
                squared,
                ..DistanceOptions::default()
            };
            let (got, gp, gg) = loss_and_grads(pred, gt, |p, g| {
                nearest_distances_with(p, g, &opts).unwrap()
            });
            assert!(
                (got - want).abs() < tol,
                "{search:?} {squared}: {got} vs {want}"
            );
            assert_no_nan(&gp);
            assert_no_nan(&gg);
            let (ep, eg) = (max_abs_diff(&gp, &gp_want), max_abs_diff(&gg, &gg_want));
            assert!(
                ep < tol && eg < tol,
                "{search:?} squared={squared}: {ep} {eg}"
            );
        }
    }
}

#[test]
fn gradients_equal_full_matrix_autograd() {
    for (kind, seed) in [(Kind::Double, 1), (Kind::Float, 2)] {
        let pred = cloud(2, 50, seed, kind);
        let gt = cloud(2, 70, seed + 10, kind);
        check_against_reference(&pred, &gt, 1e-5);
    }
}

#[test]
fn gradients_at_exact_duplicates_are_finite_and_exact() {
    // 20 of the 50 predicted points of each element are exact copies of ground-truth points:
    // zero distances both ways.
    for kind in [Kind::Double, Kind::Float] {
        let gt = cloud(2, 70, 3, kind);
        let pred = cloud(2, 50, 4, kind);
        pred.narrow(1, 0, 20).copy_(&gt.narrow(1, 30, 20));
        check_against_reference(&pred, &gt, 1e-5);
        // Duplicates inside one cloud (ties): gradients stay finite.
        let both = Tensor::cat(&[&gt, &gt], 1);
        for squared in [false, true] {
            let opts = DistanceOptions {
                squared,
                ..DistanceOptions::default()
            };
            let (_, gp, gg) = loss_and_grads(&both, &gt, |p, g| {
                nearest_distances_with(p, g, &opts).unwrap()
            });
            assert_no_nan(&gp);
            assert_no_nan(&gg);
        }
    }
}

#[test]
fn kd_tree_dispatch_equals_brute_force() {
    let (b, n, m) = (3, 700, 1100);
    let pred = cloud(b, n, 5, Kind::Float);
    let gt = cloud(b, m, 6, Kind::Float);
    let (kab, kba) = nearest_indices(&pred, &gt, NeighbourSearch::KdTree).unwrap();
    let (bab, bba) = nearest_indices(&pred, &gt, NeighbourSearch::Brute).unwrap();
    assert_eq!(kab.size(), [b, n]);
    assert_eq!(kba.size(), [b, m]);
    assert_eq!(kab.kind(), Kind::Int64);
    let opts = |search| DistanceOptions {
        search,
        ..DistanceOptions::default()
    };
    let (kd_ab, kd_ba) =
        nearest_distances_with(&pred, &gt, &opts(NeighbourSearch::KdTree)).unwrap();
    let (br_ab, br_ba) = nearest_distances_with(&pred, &gt, &opts(NeighbourSearch::Brute)).unwrap();
    assert!(max_abs_diff(&kd_ab, &br_ab) < 1e-6);
    assert!(max_abs_diff(&kd_ba, &br_ba) < 1e-6);
    // Indices differ only where the two candidates are at the same distance (a tie up to f32
    // rounding of the two distance formulas).
    for (ki, bi, kd, bd) in [(&kab, &bab, &kd_ab, &br_ab), (&kba, &bba, &kd_ba, &br_ba)] {
        let differ = ki.ne_tensor(bi);
        let n_differ = differ.sum(Kind::Int64).int64_value(&[]);
        assert!(n_differ <= 2, "{n_differ} indices differ");
        if n_differ > 0 {
            let gap = (kd - bd)
                .abs()
                .masked_select(&differ)
                .max()
                .double_value(&[]);
            assert!(gap < 1e-6, "{gap}");
        }
    }
    // The default dispatch on CPU is the kd-tree.
    let (aab, _) = nearest_indices(&pred, &gt, NeighbourSearch::Auto).unwrap();
    assert!(aab.equal(&kab));
}

#[test]
fn kd_tree_breaks_exact_ties_by_index_and_handles_other_dtypes() {
    // gt[b] holds every point twice (rows i and i + 40): the first copy must win.
    let base = cloud(2, 40, 7, Kind::Float);
    let gt = Tensor::cat(&[&base, &base], 1);
    let pred = cloud(2, 30, 8, Kind::Float);
    let (ab, _) = nearest_indices(&pred, &gt, NeighbourSearch::KdTree).unwrap();
    assert!(ab.lt(40).all().int64_value(&[]) == 1);
    for kind in [Kind::Double, Kind::BFloat16, Kind::Half] {
        let (p, g) = (pred.to_kind(kind), gt.to_kind(kind));
        let (kd, _) = nearest_distances(&p, &g).unwrap();
        assert_eq!(kd.kind(), kind);
        let opts = DistanceOptions {
            search: NeighbourSearch::Brute,
            ..DistanceOptions::default()
        };
        let (br, _) = nearest_distances_with(&p, &g, &opts).unwrap();
        let tol = if kind == Kind::Double { 1e-12 } else { 1e-2 };
        assert!(max_abs_diff(&kd, &br) < tol, "{kind:?}");
    }
}

#[test]
fn masked_rows_neither_match_nor_are_matched() {
    let (pred_len, gt_len) = ([30i64, 50], [70i64, 45]);
    let pred = cloud(2, 50, 9, Kind::Double);
    let gt = cloud(2, 70, 10, Kind::Double);
    // Padding: garbage that would otherwise win every match, and NaN.
    let _ = pred.narrow(0, 0, 1).narrow(1, 30, 20).fill_(0.01);
    let _ = gt.narrow(0, 1, 1).narrow(1, 45, 25).fill_(f64::NAN);
    for search in [NeighbourSearch::KdTree, NeighbourSearch::Brute] {
        let p = pred.detach().set_requires_grad(true);
        let g = gt.detach().set_requires_grad(true);
        let opts = DistanceOptions {
            search,
            squared: false,
            pred_len: Some(&pred_len),
            gt_len: Some(&gt_len),
        };
        let (d_ab, d_ba) = nearest_distances_with(&p, &g, &opts).unwrap();
        let loss = masked_mean(&d_ab, Some(&pred_len)).unwrap()
            + masked_mean(&d_ba, Some(&gt_len)).unwrap();
        loss.sum(None::<Kind>).backward();
        for i in 0..2usize {
            let (pl, gl) = (pred_len[i], gt_len[i]);
            let pi = pred.narrow(0, i as i64, 1).narrow(1, 0, pl);
            let gi = gt.narrow(0, i as i64, 1).narrow(1, 0, gl);
            let (want_ab, want_ba) = reference(&pi, &gi, false);
            let got_ab = d_ab.narrow(0, i as i64, 1);
            let got_ba = d_ba.narrow(0, i as i64, 1);
            assert!(max_abs_diff(&got_ab.narrow(1, 0, pl), &want_ab) < 1e-12);
            assert!(max_abs_diff(&got_ba.narrow(1, 0, gl), &want_ba) < 1e-12);
            assert_eq!(
                got_ab
                    .narrow(1, pl, 50 - pl)
                    .abs()
                    .sum(Kind::Double)
                    .double_value(&[]),
                0.0
            );
            assert_eq!(
                got_ba
                    .narrow(1, gl, 70 - gl)
                    .abs()
                    .sum(Kind::Double)
                    .double_value(&[]),
                0.0
            );
            let want = want_ab.mean(Kind::Double) + want_ba.mean(Kind::Double);
            let got = loss.double_value(&[i as i64]);
            assert!((got - want.double_value(&[])).abs() < 1e-12);
            // No gradient reaches padding.
            let (gp, gg) = (
                p.grad().narrow(0, i as i64, 1),
                g.grad().narrow(0, i as i64, 1),
            );
            assert_no_nan(&gp);
            assert_no_nan(&gg);
            assert_eq!(
                gp.narrow(1, pl, 50 - pl)
                    .abs()
                    .sum(Kind::Double)
                    .double_value(&[]),
                0.0
            );
            assert_eq!(
                gg.narrow(1, gl, 70 - gl)
                    .abs()
                    .sum(Kind::Double)
                    .double_value(&[]),
                0.0
            );
        }
    }
    // Without lengths, the masked form is the plain one.
    let (a, _) =
        nearest_distances_masked(&pred, &gt.nan_to_num(0.0, None, None), None, None).unwrap();
    let (b, _) = nearest_distances(&pred, &gt.nan_to_num(0.0, None, None)).unwrap();
    assert!(a.equal(&b));
}

#[test]
fn bad_inputs_are_errors() {
    let ok = cloud(2, 10, 11, Kind::Float);
    let shape = |r: Result<(Tensor, Tensor)>| matches!(r, Err(Error::Shape { .. }));
    assert!(shape(nearest_distances(&ok.view([20, 3]), &ok)));
    assert!(shape(nearest_distances(&ok, &ok.view([2, 15, 2]))));
    assert!(shape(nearest_distances(&ok.to_kind(Kind::Int64), &ok)));
    assert!(shape(nearest_distances(&ok, &ok.narrow(0, 0, 1))));
    assert!(shape(nearest_indices(
        &ok,
        &ok.view([1, 20, 3]),
        NeighbourSearch::Brute
    )));
    assert!(matches!(
        nearest_distances(&ok.narrow(1, 0, 0), &ok),
        Err(Error::EmptyCloud { .. })
    ));
    let invalid = |r: Result<(Tensor, Tensor)>| matches!(r, Err(Error::InvalidArgument { .. }));
    assert!(invalid(nearest_distances_masked(
        &ok,
        &ok,
        Some(&[10]),
        None
    )));
    assert!(invalid(nearest_distances_masked(
        &ok,
        &ok,
        Some(&[10, 0]),
        None
    )));
    assert!(invalid(nearest_distances_masked(
        &ok,
        &ok,
        None,
        Some(&[11, 3])
    )));
    assert!(matches!(
        nearest_distances(&ok.full_like(f64::NAN), &cloud(2, 10, 12, Kind::Float)),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        masked_mean(&Tensor::zeros([3], (Kind::Float, Device::Cpu)), None),
        Err(Error::Shape { .. })
    ));
}
