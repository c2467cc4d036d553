use super::*;
use proptest::prelude::*;
use rand::{seq::SliceRandom, RngExt, SeedableRng};

fn random_cloud(n: usize, seed: u64, scale: f32) -> Vec<Point3> {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            [
                r.random::<f32>() * scale,
                r.random::<f32>() * scale,
                r.random::<f32>() * scale,
            ]
        })
        .collect()
}

fn assert_same(fast: &Neighbours, slow: &Neighbours) {
    assert_eq!(fast.k(), slow.k());
    assert_eq!(fast.len(), slow.len());
    for i in 0..fast.len() {
        assert_eq!(fast.row(i), slow.row(i), "row {i}");
    }
}

fn check_all(points: &[Point3], k: usize) {
    for include_self in [true, false] {
        let opts = KnnOptions { include_self };
        let max = if include_self {
            points.len()
        } else {
            points.len() - 1
        };
        if k > max {
            continue;
        }
        assert_same(
            &knn(points, k, &opts).unwrap(),
            &brute::knn(points, k, &opts),
        );
    }
    assert_same(
        &knn_cross(&points[..points.len() / 2 + 1], points, k).unwrap(),
        &brute::knn_cross(&points[..points.len() / 2 + 1], points, k),
    );
    let nn = nearest(points, &points[..points.len() / 3 + 1]).unwrap();
    let reference = brute::nearest(points, &points[..points.len() / 3 + 1]);
    assert_eq!(nn, reference);
}

#[test]
fn matches_brute_force_on_random_clouds() {
    for (n, k, seed) in [
        (1, 1, 0),
        (2, 1, 1),
        (50, 5, 2),
        (500, 20, 3),
        (2048, 20, 4),
        (3000, 7, 5),
    ] {
        check_all(&random_cloud(n, seed, 1.0), k);
    }
}

#[test]
fn matches_brute_force_on_degenerate_clouds() {
    // all points equal
    check_all(&vec![[0.25, -1.0, 3.0]; 100], 20);
    // many duplicates: 40 distinct points, each 10 times
    let base = random_cloud(40, 7, 1.0);
    let dup: Vec<Point3> = (0..400).map(|i| base[i % 40]).collect();
    check_all(&dup, 12);
    // collinear, evenly spaced (every distance is tied with its mirror)
    let line: Vec<Point3> = (0..300).map(|i| [i as f32 * 0.5, 0.0, 0.0]).collect();
    check_all(&line, 9);
    // a regular 3D lattice: massive ties at every radius
    let lattice: Vec<Point3> = (0..512)
        .map(|i| [(i % 8) as f32, ((i / 8) % 8) as f32, (i / 64) as f32])
        .collect();
    check_all(&lattice, 20);
    // huge coordinates (1e6) with millimetre structure
    let far: Vec<Point3> = random_cloud(500, 9, 1.0)
        .iter()
        .map(|p| [1e6 + p[0] * 1e3, -1e6 + p[1] * 1e3, 1e6 + p[2]])
        .collect();
    check_all(&far, 20);
    // one point
    check_all(&[[1.0, 2.0, 3.0]], 1);
}

#[test]
fn self_column_comes_first() {
    let pts = random_cloud(300, 11, 1.0);
    let nb = knn(&pts, 20, &KnnOptions::default()).unwrap();
    for i in 0..pts.len() {
        assert_eq!(nb.row(i).0[0], i as u32);
        assert_eq!(nb.row(i).1[0], 0.0);
        assert!(nb.row(i).1.windows(2).all(|w| w[0] <= w[1]));
    }
    let without = knn(
        &pts,
        20,
        &KnnOptions {
            include_self: false,
        },
    )
    .unwrap();
    assert!((0..pts.len()).all(|i| !without.row(i).0.contains(&(i as u32))));
}

#[test]
fn batch_equals_single() {
    let a = random_cloud(700, 1, 1.0);
    let b = random_cloud(90, 2, 5.0);
    let out = knn_batch(&[&a, &b], 8, &KnnOptions::default()).unwrap();
    assert_same(&out[0], &knn(&a, 8, &KnnOptions::default()).unwrap());
    assert_same(&out[1], &knn(&b, 8, &KnnOptions::default()).unwrap());
}

#[test]
fn errors_not_panics() {
    let pts = random_cloud(10, 1, 1.0);
    let opts = KnnOptions::default();
    assert!(matches!(
        knn(&pts, 0, &opts),
        Err(Error::InvalidArgument { name: "k", .. })
    ));
    assert!(matches!(
        knn(&pts, 11, &opts),
        Err(Error::InvalidArgument { name: "k", .. })
    ));
    assert!(knn(&pts, 10, &opts).is_ok());
    assert!(matches!(
        knn(
            &pts,
            10,
            &KnnOptions {
                include_self: false
            }
        ),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(knn(&[], 1, &opts), Err(Error::EmptyCloud { .. })));
    let mut bad = pts.clone();
    bad[4][1] = f32::NAN;
    assert!(matches!(
        knn(&bad, 3, &opts),
        Err(Error::NonFinite { index: 4, .. })
    ));
    bad[4][1] = f32::INFINITY;
    assert!(matches!(
        nearest(&pts, &bad),
        Err(Error::NonFinite { index: 4, .. })
    ));
    assert!(matches!(nearest(&[], &pts), Err(Error::EmptyCloud { .. })));
    assert!(matches!(
        knn_cross(&pts, &pts[..3], 4),
        Err(Error::InvalidArgument { .. })
    ));
    let msg = knn_batch(&[&pts, &bad], 2, &opts).unwrap_err().to_string();
    assert!(msg.contains("cloud 1 of the batch"), "{msg}");
}

#[test]
fn index_is_reusable() {
    let target = random_cloud(1000, 3, 1.0);
    let query = random_cloud(100, 4, 1.0);
    let index = KdIndex::build(&target).unwrap();
    assert_eq!(
        index.nearest(&query).unwrap().distances,
        brute::nearest(&query, &target).distances
    );
    assert_same(
        &index.knn(&query, 4).unwrap(),
        &brute::knn_cross(&query, &target, 4),
    );
}

fn to_tensor(batch: &[Vec<Point3>]) -> tch::Tensor {
    let flat: Vec<f32> = batch.iter().flatten().flatten().copied().collect();
    tch::Tensor::from_slice(&flat).view([batch.len() as i64, batch[0].len() as i64, 3])
}

#[test]
fn tensor_path_matches_kd_tree() {
    let clouds = vec![random_cloud(600, 21, 1.0), random_cloud(600, 22, 2.0)];
    let t = to_tensor(&clouds);
    for include_self in [true, false] {
        let (idx, d2) = tensor::knn(&t, 10, include_self).unwrap();
        assert_eq!(idx.size(), vec![2, 600, 10]);
        for (b, c) in clouds.iter().enumerate() {
            let cpu = knn(c, 10, &KnnOptions { include_self }).unwrap();
            let d: Vec<f32> = Vec::try_from(d2.get(b as i64).flatten(0, -1)).unwrap();
            for (x, y) in d.iter().zip(cpu.sq_dists()) {
                assert!((x - y).abs() <= 1e-6 * (1.0 + y), "{x} vs {y}");
            }
            if include_self {
                let first: Vec<i64> = Vec::try_from(idx.get(b as i64).select(1, 0)).unwrap();
                assert!(first.iter().enumerate().all(|(i, &j)| i as i64 == j));
            }
        }
    }
    let q = to_tensor(&[random_cloud(300, 5, 1.0), random_cloud(300, 6, 1.0)]);
    let (idx, d2) = tensor::nearest(&q, &t).unwrap();
    assert_eq!(idx.size(), vec![2, 300]);
    let qs = [random_cloud(300, 5, 1.0), random_cloud(300, 6, 1.0)];
    for b in 0..2 {
        let cpu = nearest(&qs[b], &clouds[b]).unwrap();
        let d: Vec<f32> = Vec::try_from(d2.get(b as i64)).unwrap();
        for (x, y) in d.iter().zip(&cpu.distances) {
            assert!((f64::from(*x).sqrt() - y).abs() < 1e-6, "{x} vs {y}");
        }
    }
    assert!(matches!(
        tensor::knn(
            &tch::Tensor::zeros([2, 5, 2], (tch::Kind::Float, tch::Device::Cpu)),
            2,
            true
        ),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        tensor::knn(&t, 601, true),
        Err(Error::InvalidArgument { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn prop_matches_brute_force(
        pts in prop::collection::vec(prop::array::uniform3(-3i8..=3i8), 1..120),
        k in 1usize..12,
        include_self in any::<bool>(),
    ) {
        // Small integer lattices make ties and duplicates common.
        let pts: Vec<Point3> = pts.iter().map(|p| [p[0] as f32 * 0.5, p[1] as f32, p[2] as f32 * 0.25]).collect();
        let max = if include_self { pts.len() } else { pts.len() - 1 };
        prop_assume!(k <= max);
        let opts = KnnOptions { include_self };
        let fast = knn(&pts, k, &opts).unwrap();
        let slow = brute::knn(&pts, k, &opts);
        prop_assert_eq!(fast, slow);
    }
}

#[test]
fn cell_grid_path_equals_kd_tree_path_on_surfaces_and_outliers() {
    // The fast path's home turf (a densely sampled surface), a thin slab, and a cloud with a
    // far outlier that stretches the grid; both paths must agree bit for bit.
    let mut r = rand::rngs::StdRng::seed_from_u64(77);
    let sphere: Vec<Point3> = (0..16384)
        .map(|_| loop {
            let v: [f32; 3] = [
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            ];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 0.1 && l <= 1.0 {
                break [v[0] / l * 0.5, v[1] / l * 0.5, v[2] / l * 0.5];
            }
        })
        .collect();
    let slab: Vec<Point3> = random_cloud(5000, 78, 1.0)
        .iter()
        .map(|p| [p[0], p[1], p[2] * 1e-3])
        .collect();
    let mut outlier = random_cloud(3000, 79, 1.0);
    outlier.push([500.0, -300.0, 1e4]);
    for (cloud, k) in [(&sphere, 20), (&sphere, 5), (&slab, 16), (&outlier, 20)] {
        for include_self in [true, false] {
            let fast = cells::self_knn(cloud, k, include_self);
            let tree = KdIndex::build_unchecked(cloud).self_knn(k, include_self);
            assert_same(&fast, &tree);
        }
    }
}

#[test]
fn nearest_through_cells_equals_brute_force_near_and_far() {
    // Queries on, near, and far from the target (far ones answered by the tile search), and a
    // target with duplicates (ties resolved to the smallest index on both paths).
    let target = random_cloud(3000, 90, 1.0);
    let mut query = random_cloud(800, 91, 1.0);
    query.extend(
        random_cloud(50, 92, 1.0)
            .iter()
            .map(|p| [p[0] * 40.0 - 20.0, p[1] - 5.0, p[2] + 3.0]),
    );
    query.extend_from_slice(&target[..100]);
    assert_eq!(
        nearest(&query, &target).unwrap(),
        brute::nearest(&query, &target)
    );
    let dup: Vec<Point3> = (0..600).map(|i| target[i % 150]).collect();
    assert_eq!(nearest(&query, &dup).unwrap(), brute::nearest(&query, &dup));
    let flat: Vec<Point3> = target.iter().map(|p| [p[0], p[1], 0.0]).collect();
    assert_eq!(
        nearest(&query, &flat).unwrap(),
        brute::nearest(&query, &flat)
    );
}

/// `n` points on a sphere of `radius` about the origin (a cube's random points projected).
fn sphere_cloud(n: usize, seed: u64, radius: f32) -> Vec<Point3> {
    random_cloud(n, seed, 2.0)
        .iter()
        .map(|p| {
            let c = [p[0] - 1.0, p[1] - 1.0, p[2] - 1.0];
            let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt().max(1e-3);
            c.map(|v| radius * v / l)
        })
        .collect()
}

#[test]
fn nearest_off_the_target_surface_equals_brute_force_on_every_path() {
    // A prediction-like cloud: the target a sampled unit sphere (grid cells ~0.08), the
    // queries on it and up to 0.24 off it (decided by the first block, the block widened by
    // one ring and by two, or left undecided), plus far outliers, few (answered by scanning
    // every point) or many (the tile search, before it the kd-tree). Instrumented once, every
    // path ran.
    let sphere = sphere_cloud(4000, 70, 1.0);
    let near: Vec<Point3> = sphere
        .iter()
        .enumerate()
        .map(|(i, p)| p.map(|v| v * (1.0 + 0.06 * (i % 9) as f32 - 0.24)))
        .collect();
    for far_count in [10, 600] {
        let mut query = near.clone();
        query.extend(
            random_cloud(far_count, 71, 1.0)
                .iter()
                .map(|p| p.map(|v| v * 10.0 + 3.0)),
        );
        assert_eq!(
            nearest(&query, &sphere).unwrap(),
            brute::nearest(&query, &sphere),
            "{far_count} far queries"
        );
    }
}

#[test]
fn kd_tree_fallback_keeps_the_smallest_index_among_exact_ties() {
    // A shuffled integer lattice (with duplicates) and queries far above it on half-integer
    // columns, each twice: their nearest points tie exactly, and far from the grid the tile
    // search answers. Both it and the kd-tree must answer the smallest index, as brute
    // force does.
    let mut lattice: Vec<Point3> = (0..64)
        .map(|i| [(i % 4) as f32, ((i / 4) % 4) as f32, (i / 16) as f32])
        .collect();
    lattice.extend_from_within(..20);
    lattice.shuffle(&mut rand::rngs::StdRng::seed_from_u64(11));
    let mut query = Vec::new();
    for x in 0..7 {
        for y in 0..7 {
            let q = [x as f32 * 0.5, y as f32 * 0.5, 20.0 + (x % 3) as f32];
            query.push(q);
            query.push(q);
        }
    }
    let want = brute::nearest(&query, &lattice);
    assert_eq!(nearest(&query, &lattice).unwrap(), want);
    assert_eq!(
        KdIndex::build(&lattice).unwrap().nearest(&query).unwrap(),
        want
    );
}

#[test]
fn clustered_clouds_exercise_the_wider_blocks_and_the_tree() {
    // Tight clusters far apart: most queries need neighbours from other clusters, beyond the
    // 3×3×3 block (wider rings, then the kd-tree's or the tiles' answer). Must still equal
    // brute force.
    let mut r = rand::rngs::StdRng::seed_from_u64(5);
    let centres = random_cloud(30, 6, 10.0);
    let pts: Vec<Point3> = (0..600)
        .map(|i| {
            let c = centres[i % 30];
            [
                c[0] + r.random::<f32>() * 0.05,
                c[1] + r.random::<f32>() * 0.05,
                c[2] + r.random::<f32>() * 0.05,
            ]
        })
        .collect();
    for (k, include_self) in [(20, true), (25, false), (45, true)] {
        let opts = KnnOptions { include_self };
        assert_same(&knn(&pts, k, &opts).unwrap(), &brute::knn(&pts, k, &opts));
    }
}

#[test]
fn queries_whose_squared_distance_overflows_still_get_an_answer() {
    // Finite coordinates can still overflow f32 when squared (a diverging ICP iterate, a
    // stray prediction): kiddo then finds no candidate, and every path must still answer
    // (the smallest index among the equally infinite distances, as brute force does).
    let target = random_cloud(500, 40, 1.0);
    let query = vec![
        [3.0e38, -3.0e38, 1.0],
        [2.0e19, 2.0e19, 2.0e19],
        [0.5, 0.5, 0.5],
    ];
    let want = brute::nearest(&query, &target);
    assert_eq!(nearest(&query, &target).unwrap(), want);
    assert_eq!(
        KdIndex::build(&target).unwrap().nearest(&query).unwrap(),
        want
    );
    let k3 = KdIndex::build(&target).unwrap().knn(&query, 3).unwrap();
    assert_eq!(k3, brute::knn_cross(&query, &target, 3));
}

#[test]
fn ties_that_kiddos_radius_query_misses_are_still_resolved() {
    // A real case (a completion with repeated scan points, queried by ICP in `study
    // registration`; reduced to 4,097 points): 8 copies of one point tie as the query's nearest,
    // yet kiddo's `within(d)` at exactly their distance returns nothing — its pruning rounds
    // them out — and the tie-breaking once indexed the empty list and panicked. The fixture is
    // the target's points then the query, as little-endian f32 triples.
    let raw = include_bytes!("testdata/within_boundary.f32le");
    let v: Vec<f32> = raw
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let mut pts: Vec<Point3> = v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let query = vec![pts.pop().expect("the query")];
    let want = brute::nearest(&query, &pts);
    assert_eq!(KdIndex::build(&pts).unwrap().nearest(&query).unwrap(), want);
    assert_eq!(nearest(&query, &pts).unwrap(), want);
    assert_eq!(
        KdIndex::build(&pts).unwrap().knn(&query, 5).unwrap(),
        brute::knn_cross(&query, &pts, 5)
    );
}

#[test]
fn repeated_points_like_a_merged_completion_match_brute_force() {
    // A completion of a sparse scan repeats scan points (the merge refills with repetition),
    // so exact ties at non-zero distances are common; both paths must break them as brute force.
    let base = random_cloud(300, 41, 1.0);
    let mut r = rand::rngs::StdRng::seed_from_u64(3);
    for reps in [8usize, 64] {
        let mut target: Vec<Point3> = (0..300 * reps).map(|i| base[i % 300]).collect();
        target.shuffle(&mut r);
        target.extend(random_cloud(5000, 42, 1.0));
        let query = random_cloud(500, 43, 1.2);
        let want = brute::nearest(&query, &target);
        let index = KdIndex::build(&target).unwrap();
        assert_eq!(index.nearest(&query).unwrap(), want, "reps {reps}");
        assert_eq!(nearest(&query, &target).unwrap(), want, "reps {reps}");
    }
}

#[test]
fn far_and_enclosed_queries_equal_brute_force_through_the_tiles() {
    // The tile search's cases: queries far outside the target (an untrained prediction, a few
    // diagonals around it) and queries enclosed by it (the centre of a sphere, equally far
    // from a whole shell, where many tiles must be scanned), on a target large enough for
    // many tiles; and exact ties across tile borders: a lattice with duplicates, queried far
    // above half-integer positions, so several lattice points in different tiles tie and the
    // smallest index must win, as in brute force.
    let sphere = sphere_cloud(6000, 80, 0.7);
    for scale in [0.8f32, 6.0] {
        let query: Vec<Point3> = random_cloud(3000, 81, 1.0)
            .iter()
            .map(|p| p.map(|v| (v - 0.5) * scale))
            .collect();
        assert_eq!(
            nearest(&query, &sphere).unwrap(),
            brute::nearest(&query, &sphere),
            "scale {scale}"
        );
    }
    let mut lattice: Vec<Point3> = (0..64 * 64)
        .map(|i| [(i % 64) as f32, (i / 64) as f32, 0.0])
        .collect();
    lattice.extend_from_within(..700);
    lattice.shuffle(&mut rand::rngs::StdRng::seed_from_u64(12));
    let query: Vec<Point3> = (0..400)
        .map(|i| {
            [
                (i % 20) as f32 * 3.5,
                (i / 20) as f32 * 3.5,
                40.0 + (i % 7) as f32,
            ]
        })
        .collect();
    assert_eq!(
        nearest(&query, &lattice).unwrap(),
        brute::nearest(&query, &lattice)
    );
}
