//! Tests of the CPU grid: the rotation against its contract and against nalgebra, the SIMD
//! kernel against its scalar twin, the patch geometry, and input errors.

use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

use super::*;

/// Normals where the equations change branch or degenerate.
fn special_normals() -> Vec<Point3> {
    vec![
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [1e-8, 0.0, -1.0],
        [0.0, 0.0, -1.0 + 1e-7],
        [0.0, 0.0, 5.0],
        [0.0, 0.0, -1e-3],
        [1e-3, -1e-3, -1.0], // inside the flip cap
        [0.0141, 0.0, -1.0], // at the cap's edge, nz ≈ −1 + FLIP_EPS
        [0.0, 0.0142, -1.0], // just outside it
        [0.05, 0.02, -1.0],  // near −ẑ, minimal-rotation branch with K = (1−c)/s
        [1e-7, 1e-7, 1.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.6, 0.8, 0.0],
        [1e-15, 0.0, -1e-15], // tiny but normalisable
        [3e18, -1e18, 2e18],  // large but normalisable
    ]
}

fn unit(n: Point3) -> [f64; 3] {
    let v = n.map(f64::from);
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / len)
}

/// `R·ẑ = n̂`, `RᵀR = I` and `det R = 1`, all to `tol`.
fn assert_rotation(r: [[f32; 3]; 3], n: Point3, tol: f64) {
    let r64 = r.map(|row| row.map(f64::from));
    let nh = unit(n);
    for d in 0..3 {
        assert!((r64[d][2] - nh[d]).abs() <= tol, "R·ẑ ≠ n̂ for {n:?}: {r:?}");
    }
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| r64[k][i] * r64[k][j]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            assert!(
                (dot - want).abs() <= tol,
                "not orthonormal for {n:?}: col {i}·col {j} = {dot}"
            );
        }
    }
    let det = nalgebra::Matrix3::from_fn(|i, j| r64[i][j]).determinant();
    assert!((det - 1.0).abs() <= tol, "det {det} for {n:?}");
}

fn normal_strategy() -> impl Strategy<Value = Point3> {
    prop_oneof![
        4 => prop::array::uniform3(-1.0f32..1.0).prop_filter("direction", |n| normalisable(*n) && n.iter().any(|c| c.abs() > 1e-3)),
        1 => prop::sample::select(special_normals()),
        // Near −ẑ, where the branches meet.
        1 => (-0.05f32..0.05, -0.05f32..0.05).prop_map(|(x, y)| [x, y, -1.0]),
    ]
}

fn point_strategy() -> impl Strategy<Value = Point3> {
    prop::array::uniform3(-10.0f32..10.0)
}

/// Random inputs of exactly `m` coarse points.
fn inputs(m: usize) -> impl Strategy<Value = (Vec<Point3>, Vec<Point3>, Vec<f32>)> {
    (
        prop::collection::vec(point_strategy(), m),
        prop::collection::vec(normal_strategy(), m),
        prop::collection::vec(0.0f32..3.0, m),
    )
}

fn config_strategy() -> impl Strategy<Value = GridConfig> {
    (1usize..7, 0.01f32..1.0).prop_map(|(size, side)| GridConfig { size, side })
}

#[test]
fn rotation_special_normals() {
    for n in special_normals() {
        assert_rotation(rotation_z_to(n), n, 1e-6);
    }
    // Exactly ±ẑ: the identity and the half-turn about x.
    assert_eq!(
        rotation_z_to([0.0, 0.0, 1.0]),
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    );
    assert_eq!(
        rotation_z_to([0.0, 0.0, -1.0]),
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
    );
    // Normalised (0, 0, −1 + 1e-7) is −ẑ in f32.
    assert_eq!(
        rotation_z_to([0.0, 0.0, -1.0 + 1e-7]),
        rotation_z_to([0.0, 0.0, -1.0])
    );
}

#[test]
fn rotation_without_direction_is_nan_not_panic() {
    for n in [
        [0.0; 3],
        [f32::NAN, 0.0, 1.0],
        [f32::INFINITY, 0.0, 0.0],
        [1e-30, 0.0, 0.0],
    ] {
        assert!(
            rotation_z_to(n).as_flattened().iter().all(|v| v.is_nan()),
            "{n:?}"
        );
    }
}

#[test]
fn offsets_are_linspace_in_row_major_order() {
    let cfg = GridConfig::default();
    let off = cfg.offsets();
    let axis = [-0.05f32, -0.1 / 6.0, 0.1 / 6.0, 0.05];
    for (s, o) in off.iter().enumerate() {
        assert!(
            (o[0] - axis[s / 4]).abs() < 1e-8 && (o[1] - axis[s % 4]).abs() < 1e-8,
            "{s}: {o:?}"
        );
    }
    // Exactly symmetric, so patches are exactly centred.
    for g in 1..20 {
        let c = GridConfig {
            size: g,
            side: 0.37,
        };
        for i in 0..g {
            assert_eq!(c.coord(i), -c.coord(g - 1 - i));
        }
    }
    assert_eq!(
        GridConfig { size: 1, side: 0.1 }.offsets(),
        vec![[0.0, 0.0]]
    );
}

#[test]
fn errors_not_panics() {
    let cfg = GridConfig::default();
    let (p, n, s) = (
        vec![[0.0f32; 3]; 2],
        vec![[0.0f32, 0.0, 1.0]; 2],
        vec![1.0f32; 2],
    );
    let invalid = |r: Result<Vec<Point3>>, which: &str| match r {
        Err(Error::InvalidArgument { name, .. }) => assert_eq!(name, which),
        other => panic!("expected invalid `{which}`, got {other:?}"),
    };
    for f in [densify, densify_scalar] {
        invalid(f(&p, &n[..1], &s, &cfg), "normals");
        invalid(f(&p, &n, &s[..1], &cfg), "sigma");
        invalid(f(&p, &[[0.0, 0.0, 1.0], [0.0; 3]], &s, &cfg), "normals");
        invalid(
            f(&p, &[[0.0, 0.0, 1.0], [1e-25, 0.0, 0.0]], &s, &cfg),
            "normals",
        );
        invalid(f(&p, &n, &[1.0, -0.5], &cfg), "sigma");
        invalid(f(&p, &n, &[1.0, f32::NAN], &cfg), "sigma");
        invalid(f(&p, &n, &[f32::INFINITY, 1.0], &cfg), "sigma");
        invalid(f(&p, &n, &s, &GridConfig { size: 0, side: 0.1 }), "size");
        invalid(f(&p, &n, &s, &GridConfig { size: 4, side: 0.0 }), "side");
        invalid(
            f(
                &p,
                &n,
                &s,
                &GridConfig {
                    size: 4,
                    side: -1.0,
                },
            ),
            "side",
        );
        invalid(
            f(
                &p,
                &n,
                &s,
                &GridConfig {
                    size: 4,
                    side: f32::INFINITY,
                },
            ),
            "side",
        );
        invalid(
            f(
                &p,
                &n,
                &s,
                &GridConfig {
                    size: usize::MAX,
                    side: 0.1,
                },
            ),
            "size",
        );
        assert!(matches!(
            f(&[[0.0, f32::NAN, 0.0], [0.0; 3]], &n, &s, &cfg),
            Err(Error::NonFinite { index: 0, .. })
        ));
        assert!(matches!(
            f(&p, &[[0.0, 0.0, 1.0], [f32::INFINITY, 0.0, 0.0]], &s, &cfg),
            Err(Error::NonFinite { index: 1, .. })
        ));
    }
    let mut out = vec![[0.0f32; 3]; 31];
    assert!(matches!(
        densify_into(&p, &n, &s, &cfg, &mut out),
        Err(Error::InvalidArgument { name: "out", .. })
    ));
    assert!(out.iter().all(|q| *q == [0.0; 3]), "out untouched on error");
    // Zero points is not an error: zero dense points.
    assert_eq!(densify(&[], &[], &[], &cfg).ok(), Some(vec![]));
    // σ = 0 collapses the patch onto p.
    let d = densify(&[[1.0, 2.0, 3.0]], &[[0.2, 0.3, 0.4]], &[0.0], &cfg).expect("valid");
    assert!(d.iter().all(|q| *q == [1.0, 2.0, 3.0]));
}

#[test]
fn parallel_path_matches_scalar() {
    // Large M takes the rayon path with a non-multiple-of-8 tail in the last chunk.
    let m = PAR_MIN + 3 * PAR_CHUNK + 13;
    let specials = special_normals();
    let centers: Vec<Point3> = (0..m)
        .map(|i| [i as f32 * 1e-3, -(i as f32).sin(), 2.0])
        .collect();
    let normals: Vec<Point3> = (0..m)
        .map(|i| {
            if i % 7 == 0 {
                specials[i % specials.len()]
            } else {
                [(i as f32).cos(), 0.5, (i as f32 * 0.3).sin()]
            }
        })
        .collect();
    let sigma: Vec<f32> = (0..m).map(|i| (i % 11) as f32 * 0.2).collect();
    for cfg in [GridConfig::default(), GridConfig::BOTTLE] {
        let fast = densify(&centers, &normals, &sigma, &cfg).expect("valid");
        let slow = densify_scalar(&centers, &normals, &sigma, &cfg).expect("valid");
        assert_eq!(fast, slow);
    }
}

#[test]
fn large_grid_beyond_stack_buffer() {
    let cfg = GridConfig {
        size: 70,
        side: 0.5,
    };
    let (p, n, s) = ([[0.0, 1.0, 2.0]; 9], [[0.1, 0.2, -0.9]; 9], [1.5; 9]);
    let fast = densify(&p, &n, &s, &cfg).expect("valid");
    assert_eq!(fast.len(), 9 * 4900);
    assert_eq!(fast, densify_scalar(&p, &n, &s, &cfg).expect("valid"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// (a) R·ẑ = n̂, orthonormal, det 1, for any normal including the special ones.
    #[test]
    fn rotation_is_proper_and_maps_z_to_n(n in normal_strategy()) {
        assert_rotation(rotation_z_to(n), n, 1e-6);
    }

    /// (b) Outside the flip cap R is the paper's minimal rotation, which is nalgebra's
    /// `rotation_between(ẑ, n)`; dense points agree with nalgebra's rotation of (σX, σY, 0) + p.
    #[test]
    fn matches_nalgebra(n in normal_strategy(), p in point_strategy(), sigma in 0.0f32..3.0, cfg in config_strategy()) {
        let nh = unit(n);
        let n64 = Vector3::new(nh[0], nh[1], nh[2]);
        let r = rotation_z_to(n);
        let dense = densify(&[p], &[n], &[sigma], &cfg).expect("valid input");
        let flipped = frame(n).n[2] <= -1.0 + FLIP_EPS;
        match Rotation3::rotation_between(&Vector3::z(), &n64) {
            Some(rot) if !flipped => {
                let m = rot.matrix();
                for i in 0..3 {
                    for j in 0..3 {
                        prop_assert!((f64::from(r[i][j]) - m[(i, j)]).abs() < 1e-5, "R[{i}][{j}] {} vs {}", r[i][j], m[(i, j)]);
                    }
                }
                for (q, o) in dense.iter().zip(cfg.offsets()) {
                    let local = Vector3::new(f64::from(sigma * o[0]), f64::from(sigma * o[1]), 0.0);
                    let want = rot * local + Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    for d in 0..3 {
                        let tol = 1e-5 * (1.0 + want[d].abs());
                        prop_assert!((f64::from(q[d]) - want[d]).abs() <= tol, "{q:?} vs {want:?}");
                    }
                }
            }
            // n ≈ −ẑ: nalgebra has no answer (or an arbitrary one); the contract still holds.
            _ => assert_rotation(r, n, 1e-6),
        }
    }

    /// (c) The SIMD kernel equals its scalar twin, for M around the lane count.
    #[test]
    fn simd_equals_scalar(
        (c, n, s) in prop::sample::select(vec![0usize, 1, 7, 8, 9, 17, 1000]).prop_flat_map(inputs),
        cfg in config_strategy(),
    ) {
        let fast = densify(&c, &n, &s, &cfg).expect("valid input");
        let slow = densify_scalar(&c, &n, &s, &cfg).expect("valid input");
        prop_assert_eq!(fast.len(), c.len() * cfg.samples_per_point());
        for (a, b) in fast.iter().zip(&slow) {
            prop_assert!((0..3).all(|d| (a[d] - b[d]).abs() <= 1e-6), "{a:?} vs {b:?}");
        }
        let mut out = vec![[f32::NAN; 3]; fast.len()];
        densify_into(&c, &n, &s, &cfg, &mut out).expect("valid input");
        prop_assert_eq!(out, fast);
    }

    /// (d) Patch geometry: in the plane through p orthogonal to n̂, centred on p, with
    /// neighbouring samples σ·l/(g−1) apart along both in-plane axes.
    #[test]
    fn patch_geometry(n in normal_strategy(), p in point_strategy(), sigma in 0.0f32..3.0, cfg in config_strategy()) {
        let dense = densify(&[p], &[n], &[sigma], &cfg).expect("valid input");
        let nh = unit(n);
        let p64 = p.map(f64::from);
        let scale = 1.0 + p64.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let d64 = |q: &Point3| [0, 1, 2].map(|d| f64::from(q[d]) - p64[d]);
        for q in &dense {
            let off = d64(q);
            let h: f64 = (0..3).map(|d| off[d] * nh[d]).sum();
            prop_assert!(h.abs() <= 2e-6 * scale, "off-plane by {h} for {q:?}");
        }
        let mut centroid = [0.0f64; 3];
        for q in &dense {
            let off = d64(q);
            for d in 0..3 {
                centroid[d] += off[d] / dense.len() as f64;
            }
        }
        prop_assert!(centroid.iter().all(|c| c.abs() <= 2e-6 * scale), "centroid offset {centroid:?}");
        let g = cfg.size;
        if g > 1 {
            let want = f64::from(sigma) * f64::from(cfg.side) / (g - 1) as f64;
            let dist = |a: &Point3, b: &Point3| (0..3).map(|d| (f64::from(a[d]) - f64::from(b[d])).powi(2)).sum::<f64>().sqrt();
            for i in 0..g {
                for j in 0..g {
                    let q = &dense[i * g + j];
                    if j + 1 < g {
                        prop_assert!((dist(q, &dense[i * g + j + 1]) - want).abs() <= 4e-6 * scale);
                    }
                    if i + 1 < g {
                        prop_assert!((dist(q, &dense[(i + 1) * g + j]) - want).abs() <= 4e-6 * scale);
                    }
                }
            }
        }
    }
}
