use super::*;
use crate::mesh::sample_surface;
use crate::shapes::{generate, Category};
use proptest::prelude::*;

/// A rigid transform from an axis-angle (degrees) and a translation.
fn motion(axis: [f64; 3], deg: f64, t: [f64; 3]) -> [[f64; 4]; 4] {
    let r = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::from(axis)), deg.to_radians());
    from_matrix(&rigid(r.matrix(), &Vector3::from(t)))
}

/// An asymmetric object (a mug: its handle fixes the rotation about the axis), with normals.
fn mug(n: usize) -> (Vec<Point3>, Vec<Point3>) {
    let c = sample_surface(&generate(Category::Mug, 3), n, 1).unwrap();
    (c.points, c.normals.unwrap())
}

fn close(e: &[[f64; 4]; 4], t: &[[f64; 4]; 4], deg: f64, dist: f64) {
    let (r, d) = transform_error(e, t);
    assert!(
        r < deg && d < dist,
        "rotation error {r}°, translation error {d}"
    );
}

#[test]
fn both_methods_recover_a_known_motion() {
    let (dst, normals) = mug(4000);
    let truth = motion([0.3, -0.5, 0.8], 15.0, [0.02, -0.01, 0.015]);
    let inv = from_matrix(&to_matrix(&truth).try_inverse().unwrap());
    // src = T⁻¹ dst, so registering src onto dst must find T.
    let src = transform_points(&inv, &dst);
    for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
        let r = icp(
            &src,
            &dst,
            Some(&normals),
            &IcpOptions {
                method,
                max_iterations: 100,
                ..IcpOptions::default()
            },
        )
        .unwrap();
        close(&r.transform, &truth, 0.05, 1e-4);
        assert!(r.rmse < 1e-4, "{method:?}: rmse {}", r.rmse);
        assert_eq!(r.inlier_fraction, 1.0);
    }
    // Point-to-plane converges in fewer iterations (its known advantage on smooth surfaces).
    let p2p = icp(&src, &dst, None, &IcpOptions::default()).unwrap();
    let p2l = icp(
        &src,
        &dst,
        Some(&normals),
        &IcpOptions {
            method: IcpMethod::PointToPlane,
            ..IcpOptions::default()
        },
    )
    .unwrap();
    assert!(
        p2l.iterations <= p2p.iterations,
        "{} vs {}",
        p2l.iterations,
        p2p.iterations
    );
}

#[test]
fn noise_and_partial_overlap_with_trimming() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let (dst, _) = mug(6000);
    // About a tilted axis: the mug's body is round, so a turn about its own axis would be
    // fixed by the handle alone.
    let truth = motion([1.0, 0.5, 0.2], 10.0, [0.01, 0.005, 0.0]);
    let inv = from_matrix(&to_matrix(&truth).try_inverse().unwrap());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let noise = Normal::new(0.0, 0.0005).unwrap();
    // The source sees only the half with x > centre, with 0.5 mm noise, and a few outliers.
    let cx = dst.iter().map(|p| p[0]).sum::<f32>() / dst.len() as f32;
    let mut half: Vec<Point3> = dst
        .iter()
        .filter(|p| p[0] > cx)
        .map(|p| [0, 1, 2].map(|d| p[d] + noise.sample(&mut rng) as f32))
        .collect();
    for _ in 0..50 {
        half.push([
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(0.0..0.3),
        ]);
    }
    let src = transform_points(&inv, &half);
    // A partial source's centroid is not the whole's: start from identity, as from a
    // previous estimate, and trim the worst pairs.
    let identity = motion([0.0, 0.0, 1.0], 0.0, [0.0; 3]);
    let options = IcpOptions {
        init: Some(identity),
        trim: 0.9,
        max_iterations: 200,
        ..IcpOptions::default()
    };
    let r = icp(&src, &dst, None, &options).unwrap();
    close(&r.transform, &truth, 1.0, 0.002);
    assert!((r.inlier_fraction - 0.9).abs() < 0.01);
    let p2l = icp(
        &src,
        &dst,
        None,
        &IcpOptions {
            method: IcpMethod::PointToPlane,
            ..options
        },
    )
    .unwrap();
    close(&p2l.transform, &truth, 1.0, 0.002);
    // A distance gate rejects the outliers too.
    let gated = icp(
        &src,
        &dst,
        None,
        &IcpOptions {
            max_distance: Some(0.02),
            trim: 1.0,
            ..options
        },
    )
    .unwrap();
    close(&gated.transform, &truth, 1.0, 0.002);
    assert!(gated.inlier_fraction < 1.0);
}

/// ICP with brute-force nearest neighbours and the same closed-form step.
fn brute_icp(src: &[Point3], dst: &[Point3], iterations: usize) -> [[f64; 4]; 4] {
    let dst64: Vec<Vector3<f64>> = dst.iter().map(v64).collect();
    let src64: Vec<Vector3<f64>> = src.iter().map(v64).collect();
    let cs = src64.iter().sum::<Vector3<f64>>() / src64.len() as f64;
    let cd = dst64.iter().sum::<Vector3<f64>>() / dst64.len() as f64;
    let mut current = rigid(&Matrix3::identity(), &(cd - cs));
    for _ in 0..iterations {
        let moved: Vec<Vector3<f64>> = src64
            .iter()
            .map(|p| (current * p.push(1.0)).xyz())
            .collect();
        let matched: Vec<Vector3<f64>> = moved
            .iter()
            .map(|m| {
                let m32 = [m.x as f32, m.y as f32, m.z as f32];
                let (mut best, mut bd) = (0, f32::INFINITY);
                for (j, q) in dst.iter().enumerate() {
                    let d = crate::knn::sq_dist(&m32, q);
                    if d < bd {
                        (best, bd) = (j, d);
                    }
                }
                dst64[best]
            })
            .collect();
        current = rigid_fit(&moved, &matched).unwrap() * current;
    }
    from_matrix(&current)
}

#[test]
fn matches_a_brute_force_twin() {
    let (dst, _) = mug(800);
    let truth = motion([1.0, 2.0, 0.5], 25.0, [0.03, 0.0, -0.02]);
    let inv = from_matrix(&to_matrix(&truth).try_inverse().unwrap());
    let src = transform_points(&inv, &dst[..500]);
    for iterations in [1, 5, 20] {
        let fast = icp(
            &src,
            &dst,
            None,
            &IcpOptions {
                max_iterations: iterations,
                tolerance: 0.0,
                ..IcpOptions::default()
            },
        )
        .unwrap();
        let twin = brute_icp(&src, &dst, iterations);
        let diff = fast
            .transform
            .iter()
            .flatten()
            .zip(twin.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-9, "after {iterations} iterations: {diff}");
    }
}

#[test]
fn degenerate_input_is_an_error_not_nan() {
    let line: Vec<Point3> = (0..50).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
    let e = icp(&line, &line, None, &IcpOptions::default()).unwrap_err();
    assert!(e.to_string().contains("collinear"), "{e}");
    let two = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
    assert!(matches!(
        icp(&two, &two, None, &IcpOptions::default()),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        icp(&[], &two, None, &IcpOptions::default()),
        Err(Error::EmptyCloud { .. })
    ));
    let nan = vec![[f32::NAN, 0.0, 0.0]; 10];
    assert!(matches!(
        icp(&nan, &two, None, &IcpOptions::default()),
        Err(Error::NonFinite { .. })
    ));
    // A single plane does not fix the in-plane motion for point-to-plane.
    let plane: Vec<Point3> = (0..400)
        .map(|i| [(i % 20) as f32 * 0.01, (i / 20) as f32 * 0.01, 0.0])
        .collect();
    let slid: Vec<Point3> = plane
        .iter()
        .map(|p| [p[0] + 0.003, p[1] + 0.002, p[2]])
        .collect();
    let e = icp(
        &slid,
        &plane,
        None,
        &IcpOptions {
            method: IcpMethod::PointToPlane,
            ..IcpOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("degenerate"), "{e}");
    // Bad options.
    for o in [
        IcpOptions {
            trim: 0.0,
            ..IcpOptions::default()
        },
        IcpOptions {
            max_iterations: 0,
            ..IcpOptions::default()
        },
        IcpOptions {
            max_distance: Some(-1.0),
            ..IcpOptions::default()
        },
        IcpOptions {
            init: Some([
                [2.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]),
            ..IcpOptions::default()
        },
    ] {
        assert!(
            matches!(
                icp(&plane, &plane, None, &o),
                Err(Error::InvalidArgument { .. })
            ),
            "{o:?}"
        );
    }
    let far: Vec<Point3> = plane
        .iter()
        .map(|p| [p[0] + 10.0, p[1], p[2] + 1.0])
        .collect();
    let gated = IcpOptions {
        max_distance: Some(0.001),
        init: Some(motion([0.0, 0.0, 1.0], 0.0, [0.0; 3])),
        ..IcpOptions::default()
    };
    assert!(icp(&far, &plane, None, &gated)
        .unwrap_err()
        .to_string()
        .contains("correspondences"));
}

#[test]
fn estimated_normals_of_a_sphere_are_radial() {
    let pts: Vec<Point3> = (0..2000)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let phi = i as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect();
    let n = estimate_normals(&pts, 12).unwrap();
    for (p, q) in pts.iter().zip(&n) {
        let dot = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
        assert!(dot > 0.99, "{p:?} {q:?}");
    }
    assert!(estimate_normals(&pts, 2).is_err());
}

#[test]
fn transform_error_measures_angle_and_offset() {
    let a = motion([0.0, 1.0, 0.0], 30.0, [1.0, 0.0, 0.0]);
    let b = motion([0.0, 1.0, 0.0], 20.0, [1.0, 0.0, 0.5]);
    let (deg, d) = transform_error(&a, &b);
    assert!((deg - 10.0).abs() < 1e-9 && (d - 0.5).abs() < 1e-12);
    assert_eq!(transform_error(&a, &a).1, 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn rigid_fit_inverts_any_motion(
        seed in 0u64..1000,
        axis in prop::array::uniform3(-1.0f64..1.0),
        deg in -179.0f64..179.0,
        t in prop::array::uniform3(-5.0f64..5.0),
    ) {
        prop_assume!(Vector3::from(axis).norm() > 1e-3);
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let a: Vec<Vector3<f64>> = (0..20).map(|_| Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))).collect();
        let m = to_matrix(&motion(axis, deg, t));
        let b: Vec<Vector3<f64>> = a.iter().map(|p| (m * p.push(1.0)).xyz()).collect();
        let fit = rigid_fit(&a, &b).unwrap();
        prop_assert!((fit - m).abs().max() < 1e-9);
        prop_assert!((fit.fixed_view::<3, 3>(0, 0).determinant() - 1.0).abs() < 1e-9);
    }
}
