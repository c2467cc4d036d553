use std::collections::HashMap;

use super::primitives::*;
use super::*;

const SEEDS: [u64; 6] = [0, 1, 2, 3, 42, 12345];

/// Every undirected edge's count of uses, and whether each directed edge is used once at most
/// (consistent orientation means each directed edge appears once, its twin once).
fn edge_counts(mesh: &TriMesh) -> (HashMap<(u32, u32), usize>, bool) {
    let mut undirected = HashMap::new();
    let mut directed = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *undirected.entry((a.min(b), a.max(b))).or_insert(0usize) += 1;
            *directed.entry((a, b)).or_insert(0usize) += 1;
        }
    }
    let consistent = directed.values().all(|&c| c == 1);
    (undirected, consistent)
}

/// Closed and consistently oriented: every edge used by exactly two triangles, in opposite
/// directions.
fn assert_watertight(mesh: &TriMesh, what: &str) {
    let (edges, consistent) = edge_counts(mesh);
    let bad = edges.values().filter(|&&c| c != 2).count();
    assert_eq!(
        bad, 0,
        "{what}: {bad} edges not shared by exactly two triangles"
    );
    assert!(consistent, "{what}: inconsistent winding");
}

/// Signed volume by the divergence theorem (positive for outward winding).
fn signed_volume(mesh: &TriMesh) -> f64 {
    (0..mesh.len())
        .map(|i| {
            let [a, b, c] = mesh.corners(i).map(|p| p.map(f64::from));
            let cx = [
                b[1] * c[2] - b[2] * c[1],
                b[2] * c[0] - b[0] * c[2],
                b[0] * c[1] - b[1] * c[0],
            ];
            (a[0] * cx[0] + a[1] * cx[1] + a[2] * cx[2]) / 6.0
        })
        .sum()
}

/// Splits a mesh into its vertex-connected components (the parts).
fn components(mesh: &TriMesh) -> Vec<TriMesh> {
    let n = mesh.vertices.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for t in &mesh.triangles {
        let a = find(&mut parent, t[0] as usize);
        for &v in &t[1..] {
            let b = find(&mut parent, v as usize);
            parent[b] = a;
        }
    }
    let mut groups: HashMap<usize, Vec<[u32; 3]>> = HashMap::new();
    for t in &mesh.triangles {
        let root = find(&mut parent, t[0] as usize);
        groups.entry(root).or_default().push(*t);
    }
    groups
        .into_values()
        .map(|triangles| TriMesh {
            vertices: mesh.vertices.clone(),
            triangles,
        })
        .collect()
}

fn size(mesh: &TriMesh) -> [f32; 3] {
    let (lo, hi) = mesh.bounds().expect("non-empty mesh");
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

/// Plausible (min, max) height and (min, max) largest horizontal extent per category, metres.
fn plausible(c: Category) -> ((f32, f32), (f32, f32)) {
    match c {
        Category::Bottle => ((0.1, 0.4), (0.04, 0.1)),
        Category::Jar => ((0.07, 0.22), (0.06, 0.16)),
        Category::Can => ((0.05, 0.21), (0.05, 0.11)),
        Category::Cup => ((0.06, 0.15), (0.05, 0.11)),
        Category::Mug => ((0.07, 0.13), (0.09, 0.16)),
        Category::Bowl => ((0.02, 0.11), (0.12, 0.32)),
        Category::Box => ((0.04, 0.36), (0.05, 0.37)),
        Category::Ball => ((0.03, 0.26), (0.04, 0.26)),
        Category::Fruit => ((0.02, 0.16), (0.04, 0.25)),
        Category::Tool => ((0.005, 0.2), (0.15, 0.5)),
        Category::Utensil => ((0.002, 0.045), (0.08, 0.3)),
        Category::Plate => ((0.008, 0.1), (0.13, 0.47)),
        Category::Table => ((0.4, 1.2), (0.45, 1.85)),
        Category::Chair => ((0.7, 1.15), (0.38, 0.75)),
        Category::Lamp => ((0.25, 1.9), (0.1, 0.9)),
        Category::Sofa => ((0.65, 1.0), (1.35, 2.45)),
        Category::Cabinet => ((0.45, 2.1), (0.3, 1.3)),
    }
}

#[test]
fn every_category_is_valid_placed_sized_and_in_budget() {
    for c in Category::ALL {
        for seed in SEEDS {
            let m = generate(c, seed);
            let what = format!("{c} seed {seed}");
            assert!(
                TriMesh::new(m.vertices.clone(), m.triangles.clone()).is_ok(),
                "{what}"
            );
            let mut copy = m.clone();
            assert_eq!(copy.drop_degenerate(), 0, "{what}: degenerate triangles");
            assert!(
                (1_000..=30_000).contains(&m.len()),
                "{what}: {} triangles",
                m.len()
            );
            let (lo, hi) = m.bounds().expect("vertices");
            assert!(lo[2].abs() < 1e-6, "{what}: base at z = {}", lo[2]);
            assert!(
                (lo[0] + hi[0]).abs() < 1e-4 && (lo[1] + hi[1]).abs() < 1e-4,
                "{what}"
            );
            let [sx, sy, sz] = size(&m);
            let ((h0, h1), (w0, w1)) = plausible(c);
            assert!((h0..=h1).contains(&sz), "{what}: height {sz}");
            let w = sx.max(sy);
            assert!((w0..=w1).contains(&w), "{what}: width {w}");
        }
    }
}

#[test]
fn every_part_is_closed_and_outward() {
    for c in Category::ALL {
        for seed in SEEDS {
            let m = generate(c, seed);
            assert_watertight(&m, &format!("{c} seed {seed}"));
            for (k, part) in components(&m).iter().enumerate() {
                let v = signed_volume(part);
                assert!(v > 0.0, "{c} seed {seed} part {k}: signed volume {v}");
            }
        }
    }
}

#[test]
fn generation_is_deterministic_and_seeds_differ() {
    for c in Category::ALL {
        assert_eq!(generate(c, 9), generate(c, 9), "{c}");
        let a = generate(c, 1).bounds();
        let b = generate(c, 2).bounds();
        assert_ne!(a, b, "{c}: seeds 1 and 2 give the same bounds");
    }
    // Categories with the same seed draw from different streams.
    assert_ne!(
        generate(Category::Cup, 5).bounds(),
        generate(Category::Bowl, 5).bounds()
    );
}

#[test]
fn generate_many_matches_generate_and_is_stable() {
    let many = generate_many(Category::Bottle, 6, 77);
    assert_eq!(many.len(), 6);
    for (i, m) in many.iter().enumerate() {
        assert_eq!(*m, generate(Category::Bottle, item_seed(77, i as u64)));
    }
    assert_eq!(many, generate_many(Category::Bottle, 6, 77));
    assert_ne!(many[0], many[1]);
}

#[test]
fn open_vessels_have_an_inside() {
    for c in Category::ALL.into_iter().filter(|c| c.is_open_vessel()) {
        for seed in SEEDS {
            let m = generate(c, seed);
            let h = size(&m)[2];
            // The vessel's axis: the centre of its bottom disc (the mug handle shifts the box).
            let base: Vec<_> = m.vertices.iter().filter(|p| p[2] < 1e-6).collect();
            let axis = [0, 1].map(|d| base.iter().map(|p| p[d]).sum::<f32>() / base.len() as f32);
            // Triangles in the top fifth whose normal points toward the z axis: the inner wall.
            let inward = (0..m.len())
                .filter(|&i| {
                    let [a, b, cc] = m.corners(i);
                    let centre = [0, 1, 2].map(|d| (a[d] + b[d] + cc[d]) / 3.0);
                    let radial = normalize([centre[0] - axis[0], centre[1] - axis[1], 0.0]);
                    let n = m.face_normal(i);
                    centre[2] > 0.8 * h && dot(n, radial) < -0.5
                })
                .count();
            assert!(
                inward > 20,
                "{c} seed {seed}: {inward} inner-wall triangles near the rim"
            );
            // And an inner floor: up-facing triangles around a pole on the axis above the base.
            let (lo, hi) = m.bounds().expect("vertices");
            let floor = (0..m.len())
                .filter(|&i| {
                    let on_axis_above_base = m.corners(i).iter().any(|p| {
                        let r = (p[0] - axis[0]).hypot(p[1] - axis[1]);
                        r < 0.03 * (hi[0] - lo[0]) && p[2] > 0.001 && p[2] < 0.3 * h
                    });
                    m.face_normal(i)[2] > 0.9 && on_axis_above_base
                })
                .count();
            assert!(floor > 0, "{c} seed {seed}: no inner floor");
        }
    }
}

/// The thin and flat families are what they are for: far lower than they are long, with both
/// slender (cutlery) and wide (scissors, clamps) utensils among a couple of dozen seeds.
#[test]
fn utensils_and_plates_are_thin_and_flat() {
    for seed in 0..24 {
        let [sx, sy, sz] = size(&generate(Category::Utensil, seed));
        assert!(
            sz < 0.25 * sx.max(sy),
            "utensil seed {seed}: {sx} × {sy} × {sz}"
        );
        let [sx, sy, sz] = size(&generate(Category::Plate, seed));
        assert!(
            sz < 0.45 * sx.max(sy),
            "plate seed {seed}: {sx} × {sy} × {sz}"
        );
    }
    // Scissors and clamps are wide across x; cutlery is slender.
    let aspects: Vec<f32> = (0..24)
        .map(|seed| {
            let [sx, sy, _] = size(&generate(Category::Utensil, seed));
            sy / sx
        })
        .collect();
    assert!(
        aspects.iter().any(|&a| a < 0.12),
        "no slender utensil: {aspects:?}"
    );
    assert!(
        aspects.iter().any(|&a| a > 0.2),
        "no wide utensil: {aspects:?}"
    );
}

fn coefficient_of_variation(xs: &[f32]) -> f32 {
    let n = xs.len() as f32;
    let mean = xs.iter().sum::<f32>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n;
    var.sqrt() / mean
}

#[test]
fn proportions_vary_over_seeds() {
    const MIN_CV: f32 = 0.08;
    for c in Category::ALL {
        let sizes: Vec<[f32; 3]> = (0..20).map(|s| size(&generate(c, s))).collect();
        let heights: Vec<f32> = sizes.iter().map(|s| s[2]).collect();
        let widths: Vec<f32> = sizes.iter().map(|s| s[0].max(s[1])).collect();
        let aspect: Vec<f32> = heights.iter().zip(&widths).map(|(h, w)| h / w).collect();
        let cv = [&heights, &widths, &aspect].map(|v| coefficient_of_variation(v));
        assert!(
            cv.iter().filter(|&&x| x > MIN_CV).count() >= 2,
            "{c}: coefficients of variation (height, width, aspect) {cv:?}"
        );
    }
}

#[test]
fn names_parse_and_display() {
    for c in Category::ALL {
        assert_eq!(c.name().parse::<Category>().expect("valid name"), c);
        assert_eq!(c.to_string(), c.name());
        assert!(!c.description().is_empty());
    }
    assert_eq!(
        "Cabinet".parse::<Category>().expect("case"),
        Category::Cabinet
    );
    let err = "spaceship".parse::<Category>().expect_err("unknown");
    let msg = err.to_string();
    assert!(msg.contains("spaceship") && msg.contains("bottle") && msg.contains("cabinet"));
    assert_eq!(
        Category::household().len() + Category::furniture().len(),
        Category::ALL.len()
    );
    assert!(Category::furniture().contains(&Category::Sofa));
    assert!(Category::household().contains(&Category::Fruit));
    assert!(Category::household().contains(&Category::Plate));
    assert!(!Category::furniture().contains(&Category::Utensil));
}

#[test]
fn primitives_are_closed_and_outward() {
    let cylinder = revolve(&[[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [0.0, 2.0]], 64, false);
    assert_watertight(&cylinder, "capped cylinder");
    let v = signed_volume(&cylinder);
    assert!(
        (v - 2.0 * std::f64::consts::PI).abs() < 0.02,
        "cylinder volume {v}"
    );

    let t = torus(1.0, 0.25, 64, 32);
    assert_watertight(&t, "torus");
    let v = signed_volume(&t);
    let exact = 2.0 * std::f64::consts::PI.powi(2) * 1.0 * 0.25f64.powi(2);
    assert!(
        (v - exact).abs() < 0.02 * exact,
        "torus volume {v} vs {exact}"
    );

    let b = rounded_box([0.5, 0.3, 0.2], 0.05, 3, [6, 4, 3]);
    assert_watertight(&b, "rounded box");
    let full = 1.0 * 0.6 * 0.4;
    assert!(signed_volume(&b) > 0.97 * full && signed_volume(&b) < full);
    let sharp = rounded_box([0.5, 0.3, 0.2], 0.0, 3, [2, 2, 2]);
    assert_watertight(&sharp, "sharp box");
    assert!((signed_volume(&sharp) - full).abs() < 1e-6);

    let tube = sweep_tube(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.5],
            [1.0, 1.0, 1.0],
            [0.0, 2.0, 1.0],
        ],
        0.1,
        12,
    );
    assert_watertight(&tube, "tube");
    assert!(signed_volume(&tube) > 0.0);

    let mut c = cylinder_between([1.0, 2.0, 3.0], [1.0, 2.0, 1.0], 0.2, 0.1, 24);
    assert_watertight(&c, "downward cone");
    assert!(signed_volume(&c) > 0.0);
    c.flip();
    assert!(signed_volume(&c) < 0.0);

    let s = unit_sphere(24, 48);
    assert_watertight(&s, "sphere");
    let v = signed_volume(&s);
    assert!(
        (v - 4.0 / 3.0 * std::f64::consts::PI).abs() < 0.05,
        "sphere volume {v}"
    );

    let mut p = Profile::new();
    p.push(0.04, 0.0);
    p.line_to(0.05, 0.1, 10);
    let vessel = open_vessel(&p.points, 0.004, 0.008, 32);
    assert_watertight(&vessel, "open vessel");
    let v = signed_volume(&vessel);
    // Wall volume: well under the solid frustum's, well over zero.
    let solid =
        std::f64::consts::PI * 0.1 / 3.0 * (0.04f64.powi(2) + 0.04 * 0.05 + 0.05f64.powi(2));
    assert!(
        v > 0.1 * solid && v < 0.5 * solid,
        "vessel wall volume {v} vs solid {solid}"
    );
}

#[test]
fn superellipsoid_radius_matches_axes() {
    let r = [0.3, 0.2, 0.1];
    for (d, want) in [
        ([1.0, 0.0, 0.0], 0.3),
        ([0.0, 1.0, 0.0], 0.2),
        ([0.0, 0.0, 1.0], 0.1),
    ] {
        for e in [0.5, 1.0, 1.5] {
            assert!((superellipsoid_radius(d, r, e, e) - want).abs() < 1e-5);
        }
    }
}

/// Prints triangle counts and sizes per category (`-- --ignored --nocapture`).
#[test]
#[ignore = "report for tuning"]
fn report_stats() {
    for c in Category::ALL {
        let meshes: Vec<TriMesh> = (0..20).map(|s| generate(c, s)).collect();
        let tris: Vec<usize> = meshes.iter().map(TriMesh::len).collect();
        let h: Vec<f32> = meshes.iter().map(|m| size(m)[2]).collect();
        let w: Vec<f32> = meshes.iter().map(|m| size(m)[0].max(size(m)[1])).collect();
        let range = |v: &[f32]| {
            (
                v.iter().copied().fold(f32::MAX, f32::min),
                v.iter().copied().fold(f32::MIN, f32::max),
            )
        };
        println!(
            "{c:8} tris {:5}..{:5}  height {:.3?}  width {:.3?}",
            tris.iter().min().unwrap_or(&0),
            tris.iter().max().unwrap_or(&0),
            range(&h),
            range(&w)
        );
    }
}

/// Writes every category to `$GASCN_SHAPES_DUMP/<name>_<seed>.off` for a visual check:
/// `GASCN_SHAPES_DUMP=/tmp/shapes cargo test -p gascn-core --lib shapes -- --ignored`.
#[test]
#[ignore = "writes files; for looking at the shapes"]
fn dump_off_files() {
    let Ok(dir) = std::env::var("GASCN_SHAPES_DUMP") else {
        return;
    };
    std::fs::create_dir_all(&dir).expect("dump dir");
    for c in Category::ALL {
        for seed in 0..8 {
            let m = generate(c, seed);
            let mut s = format!("OFF\n{} {} 0\n", m.vertices.len(), m.len());
            for v in &m.vertices {
                s += &format!("{} {} {}\n", v[0], v[1], v[2]);
            }
            for t in &m.triangles {
                s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
            }
            std::fs::write(format!("{dir}/{c}_{seed}.off"), s).expect("write");
        }
    }
}
