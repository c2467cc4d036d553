//! Tests of the virtual camera against analytic geometry, and of its determinism and errors.

#![allow(clippy::unwrap_used)]

use nalgebra::Isometry3;

use super::*;
use crate::cloud::Point3;
use crate::error::Error;
use crate::mesh::TriMesh;

// ---------------------------------------------------------------- test meshes

/// A UV sphere of radius `r` at the origin: `rings` latitude bands, `segments` longitudes,
/// `2 · segments · (rings − 1)` triangles. Its vertices lie on the sphere, so every point of
/// it lies in `[r · cos(h), r]` for the half-diagonal angle `h` of a cell.
fn uv_sphere(r: f32, rings: u32, segments: u32) -> TriMesh {
    let mut vertices = vec![[0.0, 0.0, r]];
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            vertices.push([
                r * theta.sin() * phi.cos(),
                r * theta.sin() * phi.sin(),
                r * theta.cos(),
            ]);
        }
    }
    vertices.push([0.0, 0.0, -r]);
    let south = vertices.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        triangles.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b) = (ring(i, j), ring(i, j + 1));
            let (c, d) = (ring(i + 1, j), ring(i + 1, j + 1));
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
    }
    TriMesh::new(vertices, triangles).unwrap()
}

/// The ~16k-triangle sphere used throughout (and in the bench).
fn sphere(r: f32) -> TriMesh {
    uv_sphere(r, 64, 128)
}

/// A square grid of `n × n` quads (two triangles each) spanning `origin + s·a + t·b`,
/// `s, t ∈ [0, 1]`.
fn grid_patch(origin: [f32; 3], a: [f32; 3], b: [f32; 3], n: u32) -> TriMesh {
    let mut vertices = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let (s, t) = (i as f32 / n as f32, j as f32 / n as f32);
            vertices.push([0, 1, 2].map(|d| origin[d] + s * a[d] + t * b[d]));
        }
    }
    let id = |i: u32, j: u32| i * (n + 1) + j;
    let mut triangles = Vec::new();
    for i in 0..n {
        for j in 0..n {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(vertices, triangles).unwrap()
}

/// An axis-aligned box `[-h, h]` with every face split into `n × n` quads.
fn aa_box(h: [f32; 3], n: u32) -> TriMesh {
    let mut mesh = TriMesh::default();
    for axis in 0..3 {
        let (p, q) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0f32, 1.0] {
            let mut origin = [0.0; 3];
            origin[axis] = sign * h[axis];
            origin[p] = -h[p];
            origin[q] = -h[q];
            let mut a = [0.0; 3];
            a[p] = 2.0 * h[p];
            let mut b = [0.0; 3];
            b[q] = 2.0 * h[q];
            mesh.append(&grid_patch(origin, a, b, n));
        }
    }
    mesh
}

fn norm(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn f64p(p: Point3) -> [f64; 3] {
    p.map(f64::from)
}

fn unit(p: [f64; 3]) -> [f64; 3] {
    let n = norm(p);
    p.map(|c| c / n)
}

/// The camera at `eye` looking at the origin with a generic up vector.
fn looking_at_origin(eye: [f64; 3]) -> Pose {
    Pose::look_at(eye, [0.0; 3], [0.0, 0.0, 1.0]).unwrap()
}

// ---------------------------------------------------------------- intrinsics and poses

#[test]
fn default_intrinsics_are_pcn() {
    let k = Intrinsics::default();
    assert_eq!(
        (k.width, k.height, k.fx, k.fy, k.cx, k.cy),
        (160, 120, 100.0, 100.0, 80.0, 60.0)
    );
    assert_eq!(Intrinsics::centered(160, 120, 100.0).unwrap(), k);
    let p = k.unproject(12.0, 34.0, 2.5);
    let uv = k.project(p);
    assert!((uv[0] - 12.0).abs() < 1e-12 && (uv[1] - 34.0).abs() < 1e-12);
}

#[test]
fn bad_intrinsics_are_rejected() {
    for (w, h, fx, fy, cx, cy) in [
        (0, 120, 100.0, 100.0, 80.0, 60.0),
        (160, 0, 100.0, 100.0, 80.0, 60.0),
        (160, 120, 0.0, 100.0, 80.0, 60.0),
        (160, 120, 100.0, -1.0, 80.0, 60.0),
        (160, 120, f64::NAN, 100.0, 80.0, 60.0),
        (160, 120, 100.0, 100.0, f64::INFINITY, 60.0),
    ] {
        let e = Intrinsics::new(w, h, fx, fy, cx, cy).unwrap_err();
        assert!(
            matches!(
                e,
                Error::InvalidArgument {
                    name: "intrinsics",
                    ..
                }
            ),
            "{e}"
        );
    }
}

#[test]
fn look_at_points_the_optical_axis_at_the_target() {
    let eye = [1.0, -2.0, 0.5];
    let target = [0.2, 0.1, -0.3];
    let pose = Pose::look_at(eye, target, [0.0, 0.0, 1.0]).unwrap();
    let f = pose.forward();
    let want = unit([0, 1, 2].map(|d| target[d] - eye[d]));
    assert!((dot(f, want) - 1.0).abs() < 1e-12);
    assert_eq!(pose.eye(), eye);
    // Image "up" (camera −y) has a positive component along world up.
    let down = pose.camera_to_object.rotation * nalgebra::Vector3::y();
    assert!(down.z < 0.0);
    // The target is on the optical axis: it projects to the principal point.
    let t_cam = pose.object_to_camera() * nalgebra::Point3::from(target);
    assert!(t_cam.x.abs() < 1e-12 && t_cam.y.abs() < 1e-12 && t_cam.z > 0.0);
}

#[test]
fn look_at_handles_view_parallel_to_up() {
    for eye in [[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]] {
        let pose = Pose::look_at(eye, [0.0; 3], [0.0, 0.0, 1.0]).unwrap();
        let r = pose.camera_to_object.rotation.to_rotation_matrix();
        let m = r.matrix();
        assert!((m.transpose() * m - nalgebra::Matrix3::identity()).norm() < 1e-12);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!((dot(pose.forward(), unit(eye.map(|c: f64| -c))) - 1.0).abs() < 1e-12);
    }
    assert!(Pose::look_at([1.0; 3], [1.0; 3], [0.0, 0.0, 1.0]).is_err());
    assert!(Pose::look_at([1.0; 3], [0.0; 3], [0.0; 3]).is_err());
}

#[test]
fn random_poses_orbit_the_origin_uniformly_and_deterministically() {
    let poses = random_poses(4000, 2.5, 11).unwrap();
    assert_eq!(poses, random_poses(4000, 2.5, 11).unwrap());
    assert_ne!(poses, random_poses(4000, 2.5, 12).unwrap());
    let mut mean = [0.0; 3];
    let mut mean_right = [0.0; 3];
    for p in &poses {
        let eye = p.eye();
        assert!((norm(eye) - 2.5).abs() < 1e-9);
        // Looks at the origin.
        assert!((dot(p.forward(), unit(eye)) + 1.0).abs() < 1e-9);
        let right = p.camera_to_object.rotation * nalgebra::Vector3::x();
        for d in 0..3 {
            mean[d] += eye[d] / 2.5 / poses.len() as f64;
            mean_right[d] += right[d] / poses.len() as f64;
        }
    }
    // Uniform directions and rolls: mean direction and mean camera x axis near zero
    // (standard error ≈ 1/sqrt(3 · 4000) ≈ 0.009 per coordinate).
    assert!(norm(mean) < 0.05, "{mean:?}");
    assert!(norm(mean_right) < 0.05, "{mean_right:?}");
    assert!(random_poses(1, 0.0, 0).is_err());
}

#[test]
fn auto_distance_fits_the_sphere_in_the_narrow_field_of_view() {
    let k = Intrinsics::default();
    let mesh = sphere(1.0);
    // Margin 1.1: the silhouette stays clear of the border.
    let d = auto_distance(1.0, &k, 1.1).unwrap();
    let image = render_depth(&mesh, &k, &looking_at_origin([d, 0.0, 0.0]));
    let (w, h) = (k.width, k.height);
    let border = (0..w)
        .flat_map(|u| [(u, 0), (u, h - 1)])
        .chain((0..h).flat_map(|v| [(0, v), (w - 1, v)]));
    assert!(border.clone().all(|(u, v)| image.depth_at(u, v).is_none()));
    // Margin 1: the disc reaches the top and bottom rows (within tessellation).
    let d1 = auto_distance(1.0, &k, 1.0).unwrap();
    let image = render_depth(&mesh, &k, &looking_at_origin([d1, 0.0, 0.0]));
    let rows_hit: Vec<u32> = (0..h)
        .filter(|&v| (0..w).any(|u| image.depth_at(u, v).is_some()))
        .collect();
    assert!(
        rows_hit[0] <= 1 && *rows_hit.last().unwrap() >= h - 2,
        "{rows_hit:?}"
    );
    assert!(auto_distance(0.0, &k, 1.1).is_err());
    assert!(auto_distance(1.0, &k, 0.5).is_err());
}

// ---------------------------------------------------------------- sphere geometry

#[test]
fn sphere_points_lie_on_the_visible_cap() {
    let (r, d) = (1.0f64, 3.0f64);
    let mesh = sphere(r as f32);
    let k = Intrinsics::default();
    let eye_dir = unit([1.0, 2.0, 3.0]);
    let pose = looking_at_origin(eye_dir.map(|c| c * d));
    let image = render_depth(&mesh, &k, &pose);
    let cloud = back_project(&image, &k, &pose);
    assert!(cloud.len() > 3000);
    // Inscribed tessellation: points are inside the sphere by at most the cell sagitta
    // (half-diagonal of a cell ≈ 0.035 rad → 1 − cos ≈ 6e-4).
    let tol = 1e-3;
    let mut min_cos = f64::INFINITY;
    for p in &cloud.points {
        let p = f64p(*p);
        let rho = norm(p);
        assert!(
            rho <= r * (1.0 + 1e-5) && rho >= r * (1.0 - tol),
            "|p| = {rho}"
        );
        min_cos = min_cos.min(dot(unit(p), eye_dir));
    }
    // Only the cap visible from the eye (cos > r/d), and all of it up to the limb.
    let limb = r / d;
    assert!(min_cos > limb - 0.02, "min cos {min_cos} vs limb {limb}");
    assert!(min_cos < limb + 0.05, "min cos {min_cos} vs limb {limb}");
    // The centre pixel looks at the sphere's nearest point.
    let z = f64::from(image.depth_at(80, 60).unwrap());
    assert!((z - (d - r)).abs() < tol * r, "centre depth {z}");
}

#[test]
fn sphere_silhouette_matches_the_analytic_disc() {
    let (r, d) = (1.0f64, 3.0f64);
    let mesh = sphere(r as f32);
    let k = Intrinsics::default();
    let pose = looking_at_origin([0.0, -d, 0.0]);
    let image = render_depth(&mesh, &k, &pose);
    // Centred on the axis, the sphere projects to a disc of radius f · tan(asin(r/d)).
    let alpha = (r / d).asin();
    let radius = k.fx * alpha.tan();
    let analytic = std::f64::consts::PI * radius * radius;
    let count = image.valid_count() as f64;
    assert!(
        (count / analytic - 1.0).abs() < 0.02,
        "{count} px vs {analytic:.0}"
    );
    // No holes: every pixel centre well inside the disc has a return, none well outside.
    for v in 0..k.height {
        for u in 0..k.width {
            let rho = (f64::from(u) - k.cx).hypot(f64::from(v) - k.cy);
            let hit = image.depth_at(u, v).is_some();
            if rho < radius - 0.5 {
                assert!(hit, "hole at ({u}, {v})");
            }
            if rho > radius + 0.5 {
                assert!(!hit, "stray return at ({u}, {v})");
            }
        }
    }
}

// ---------------------------------------------------------------- box geometry

/// Convex hull (counter-clockwise in image coordinates) by Andrew's monotone chain.
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Signed distance (pixels) from `p` to the boundary of a convex hull, positive inside.
fn inside_distance(hull: &[[f64; 2]], p: [f64; 2]) -> f64 {
    (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            ((p[1] - a[1]) * ex - (p[0] - a[0]) * ey) / ex.hypot(ey)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn box_points_lie_on_the_faces_facing_the_camera_without_cracks() {
    let h = [0.5f32, 0.3, 0.2];
    let mesh = aa_box(h, 4);
    let k = Intrinsics::new(320, 240, 200.0, 200.0, 160.0, 120.0).unwrap();
    let eye = [2.0, 1.5, 1.2];
    let pose = looking_at_origin(eye);
    let image = render_depth(&mesh, &k, &pose);
    let cloud = back_project(&image, &k, &pose);
    // Every point is on the +x, +y or +z face (the ones facing this eye).
    for p in &cloud.points {
        let on_face =
            (0..3).any(|a| (p[a] - h[a]).abs() < 1e-4 && (0..3).all(|b| p[b].abs() <= h[b] + 1e-4));
        assert!(on_face, "{p:?} is on no visible face");
    }
    // The silhouette is the hull of the projected corners; every pixel centre inside it has
    // a return (the shared edges inside faces and between faces leave no cracks).
    let to_cam = pose.object_to_camera();
    let corners = (0..8).map(|i| {
        let c = [0, 1, 2].map(|d| {
            if i >> d & 1 == 1 {
                f64::from(h[d])
            } else {
                -f64::from(h[d])
            }
        });
        k.project((to_cam * nalgebra::Point3::from(c)).coords.into())
    });
    let hull = convex_hull(corners.collect());
    let mut inside = 0;
    for v in 0..k.height {
        for u in 0..k.width {
            let s = inside_distance(&hull, [f64::from(u), f64::from(v)]);
            let hit = image.depth_at(u, v).is_some();
            if s > 1e-3 {
                inside += 1;
                assert!(hit, "crack at ({u}, {v})");
            } else if s < -1e-3 {
                assert!(!hit, "stray return at ({u}, {v})");
            }
        }
    }
    assert!(inside > 2000, "{inside} pixels inside");
}

#[test]
fn pixel_aligned_grid_has_no_cracks() {
    // A fronto-parallel grid whose vertices project exactly onto pixel centres: every edge
    // runs through pixel centres, the hardest case for a fill rule.
    let k = Intrinsics::default();
    let z = 2.0f32;
    let half = [80.0 * z / 100.0, 60.0 * z / 100.0];
    let mesh = grid_patch(
        [-half[0], -half[1], z],
        [2.0 * half[0], 0.0, 0.0],
        [0.0, 2.0 * half[1], 0.0],
        40,
    );
    let pose = Pose::new(Isometry3::identity());
    let image = render_depth(&mesh, &k, &pose);
    // The patch spans image x ∈ [0, 160], y ∈ [0, 120]: every pixel centre is covered.
    assert_eq!(image.valid_count(), k.pixel_count());
    assert!(image.depth.iter().all(|&d| (d - z).abs() < 1e-6));
}

#[test]
fn camera_inside_a_box_sees_every_wall_through_the_near_plane() {
    // Walls cross z = NEAR_PLANE on every side: clipping must keep the image watertight and
    // the depths exact.
    let mesh = aa_box([1.0, 1.0, 1.0], 1);
    let k = Intrinsics::default();
    let pose = Pose::look_at([0.1, 0.2, 0.0], [1.0, 0.3, 0.1], [0.0, 0.0, 1.0]).unwrap();
    let image = render_depth(&mesh, &k, &pose);
    assert_eq!(image.valid_count(), k.pixel_count());
    let cloud = back_project(&image, &k, &pose);
    for p in &cloud.points {
        let m = p.iter().fold(0.0f32, |m, c| m.max(c.abs()));
        assert!((m - 1.0).abs() < 1e-4, "{p:?} is off the walls");
    }
}

#[test]
fn triangles_behind_the_camera_are_not_drawn() {
    let mesh = sphere(1.0);
    let k = Intrinsics::default();
    // Looking away from the sphere.
    let pose = Pose::look_at([0.0, 0.0, 3.0], [0.0, 0.0, 6.0], [0.0, 1.0, 0.0]).unwrap();
    assert_eq!(render_depth(&mesh, &k, &pose).valid_count(), 0);
}

// ---------------------------------------------------------------- planes and back-projection

#[test]
fn depth_to_points_on_a_fronto_parallel_plane() {
    let k = Intrinsics::new(64, 48, 50.0, 55.0, 31.0, 25.5).unwrap();
    let z = 1.25f32;
    let depth = vec![z; k.pixel_count()];
    let pts = depth_to_points(&depth, 64, 48, &k, None).unwrap();
    assert_eq!(pts.len(), k.pixel_count());
    for (i, p) in pts.iter().enumerate() {
        let (u, v) = ((i % 64) as f64, (i / 64) as f64);
        assert_eq!(p[2], z);
        assert!((f64::from(p[0]) - (u - 31.0) * 1.25 / 50.0).abs() < 1e-6);
        assert!((f64::from(p[1]) - (v - 25.5) * 1.25 / 55.0).abs() < 1e-6);
    }
    // The mask and invalid depths remove pixels.
    let mut depth = depth;
    depth[0] = 0.0;
    depth[1] = f32::NAN;
    let mask: Vec<bool> = (0..k.pixel_count()).map(|i| i % 2 == 0).collect();
    let pts = depth_to_points(&depth, 64, 48, &k, Some(&mask)).unwrap();
    assert_eq!(pts.len(), k.pixel_count() / 2 - 1);
    assert!(depth_to_points(&depth[1..], 64, 48, &k, None).is_err());
    assert!(depth_to_points(&depth, 64, 48, &k, Some(&mask[1..])).is_err());
    assert!(depth_to_points(&depth, 48, 64, &k, None).is_err());
}

#[test]
fn back_projected_render_of_a_tilted_plane_matches_the_plane() {
    // The plane n · p = 0.1 with a large square patch on it, seen obliquely.
    let n = unit([0.2, -0.3, 1.0]);
    let a = unit([1.0, 0.0, -0.2]);
    let b = [
        n[1] * a[2] - n[2] * a[1],
        n[2] * a[0] - n[0] * a[2],
        n[0] * a[1] - n[1] * a[0],
    ];
    let c = n.map(|x| 0.1 * x);
    let s = 10.0;
    let origin = [0, 1, 2].map(|d| (c[d] - s * a[d] - s * b[d]) as f32);
    let mesh = grid_patch(
        origin,
        a.map(|x| (2.0 * s * x) as f32),
        b.map(|x| (2.0 * s * x) as f32),
        3,
    );
    let k = Intrinsics::default();
    let pose = Pose::look_at([0.5, 0.4, 2.0], [0.0, 0.1, 0.0], [0.0, 1.0, 0.0]).unwrap();
    let image = render_depth(&mesh, &k, &pose);
    assert_eq!(image.valid_count(), k.pixel_count());
    let cloud = back_project(&image, &k, &pose);
    for p in &cloud.points {
        assert!((dot(f64p(*p), n) - 0.1).abs() < 2e-5, "{p:?}");
    }
}

// ---------------------------------------------------------------- PNG files

#[test]
fn depth_png_round_trip_is_within_half_a_millimetre() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("depth.png");
    let mesh = sphere(0.1);
    let k = Intrinsics::default();
    let pose = looking_at_origin([0.3, 0.2, 0.4]);
    let image = render_depth(&mesh, &k, &pose);
    write_depth_png(&path, &image, DEFAULT_DEPTH_SCALE).unwrap();
    let png = read_depth_png(&path).unwrap();
    assert_eq!((png.width, png.height), (160, 120));
    for (raw, z) in png.data.iter().zip(&image.depth) {
        assert!((f64::from(*raw) / 1000.0 - f64::from(*z)).abs() <= 0.5e-3 + 1e-7);
        assert_eq!(*raw == 0, *z == 0.0);
    }
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    // The convenience reader gives the camera-frame cloud of the same pixels.
    let cloud = depth_png_to_cloud(&path, &k, DEFAULT_DEPTH_SCALE, None).unwrap();
    let exact = depth_to_points(&image.depth, 160, 120, &k, None).unwrap();
    assert_eq!(cloud.len(), exact.len());
    for (p, q) in cloud.points.iter().zip(&exact) {
        assert!((p[2] - q[2]).abs() <= 0.5e-3 + 1e-7);
    }
    // A depth beyond 16 bits at this scale is refused rather than wrapped.
    let mut far = image.clone();
    far.depth[0] = 70.0;
    assert!(write_depth_png(dir.path().join("far.png"), &far, 1000.0).is_err());
}

#[test]
fn mask_png_selects_pixels_and_must_match_the_depth_size() {
    let dir = tempfile::tempdir().unwrap();
    let k = Intrinsics::new(8, 6, 10.0, 10.0, 4.0, 3.0).unwrap();
    let mut image = DepthImage::empty(8, 6);
    image.depth.fill(0.5);
    let depth_path = dir.path().join("d.png");
    write_depth_png(&depth_path, &image, 1000.0).unwrap();
    let mask_path = dir.path().join("m.png");
    let mask = image::GrayImage::from_fn(8, 6, |u, _| image::Luma([if u < 3 { 255 } else { 0 }]));
    mask.save(&mask_path).unwrap();
    let read = read_mask_png(&mask_path).unwrap();
    assert_eq!(read.valid.iter().filter(|&&m| m).count(), 18);
    let cloud = depth_png_to_cloud(&depth_path, &k, 1000.0, Some(&mask_path)).unwrap();
    assert_eq!(cloud.len(), 18);
    assert!(cloud.points.iter().all(|p| (p[2] - 0.5).abs() < 1e-6));
    // A mask of another size.
    let small = dir.path().join("small.png");
    image::GrayImage::new(4, 6).save(&small).unwrap();
    let e = depth_png_to_cloud(&depth_path, &k, 1000.0, Some(&small)).unwrap_err();
    assert!(
        matches!(
            e,
            Error::InvalidArgument {
                name: "mask_path",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("small.png"));
    // Intrinsics for another size.
    let e = depth_png_to_cloud(&depth_path, &Intrinsics::default(), 1000.0, None).unwrap_err();
    assert!(matches!(e, Error::InvalidArgument { .. }), "{e}");
    assert!(depth_png_to_cloud(&depth_path, &k, 0.0, None).is_err());
}

#[test]
fn png_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.png");
    let e = read_depth_png(&missing).unwrap_err();
    assert!(
        matches!(&e, Error::Io { path, .. } if path == &missing),
        "{e}"
    );
    let e = depth_png_to_cloud(&missing, &Intrinsics::default(), 1000.0, None).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");

    let eight = dir.path().join("eight.png");
    image::GrayImage::new(4, 4).save(&eight).unwrap();
    let e = read_depth_png(&eight).unwrap_err();
    assert!(
        matches!(&e, Error::Unsupported { path, .. } if path == &eight),
        "{e}"
    );

    let rgb = dir.path().join("rgb.png");
    image::RgbImage::new(4, 4).save(&rgb).unwrap();
    let e = read_depth_png(&rgb).unwrap_err();
    assert!(
        matches!(&e, Error::Unsupported { path, .. } if path == &rgb),
        "{e}"
    );

    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let e = read_depth_png(&junk).unwrap_err();
    assert!(
        matches!(&e, Error::Format { path, .. } if path == &junk),
        "{e}"
    );
    let e = read_mask_png(&missing).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
}

// ---------------------------------------------------------------- sensor model

/// A square at depth `z` filling the view of an identity-pose camera.
fn wall(z: f32) -> TriMesh {
    let s = 4.0 * z;
    grid_patch([-s, -s, z], [2.0 * s, 0.0, 0.0], [0.0, 2.0 * s, 0.0], 1)
}

fn vga() -> Intrinsics {
    Intrinsics::centered(640, 480, 400.0).unwrap()
}

#[test]
fn noise_presets_parse() {
    assert_eq!("off".parse::<NoisePreset>().unwrap(), NoisePreset::Off);
    assert_eq!(NoisePreset::parse("Light").unwrap(), NoisePreset::Light);
    assert_eq!(
        NoisePreset::parse("realistic").unwrap(),
        NoisePreset::Realistic
    );
    assert!(NoisePreset::parse("heavy").is_err());
    for p in [NoisePreset::Off, NoisePreset::Light, NoisePreset::Realistic] {
        SensorModel::preset(p).validate().unwrap();
    }
    assert!(SensorModel::preset(NoisePreset::Off).is_off());
    let k = Intrinsics::default();
    let pose = Pose::new(Isometry3::identity());
    let mut short = DepthImage::empty(160, 120);
    short.triangle.pop();
    let realistic = SensorModel::preset(NoisePreset::Realistic);
    assert!(realistic
        .apply(&mut short, &wall(1.0), &k, &pose, 0)
        .is_err());
    let mut other_size = DepthImage::empty(16, 12);
    assert!(realistic
        .apply(&mut other_size, &wall(1.0), &k, &pose, 0)
        .is_err());
    let bad = SensorModel {
        dropout: 1.5,
        ..SensorModel::default()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn off_preset_gives_the_exact_render() {
    let mesh = sphere(1.0);
    let k = Intrinsics::default();
    let pose = looking_at_origin([2.0, 1.0, 2.0]);
    let clean = render_depth(&mesh, &k, &pose);
    let mut image = clean.clone();
    SensorModel::preset(NoisePreset::Off)
        .apply(&mut image, &mesh, &k, &pose, 5)
        .unwrap();
    assert_eq!(image, clean);
}

/// Standard deviation of the depth error over the surviving pixels of a wall at `z`.
fn measured_sigma(model: &SensorModel, z: f32, seed: u64) -> f64 {
    let (mesh, k) = (wall(z), vga());
    let pose = Pose::new(Isometry3::identity());
    let mut image = render_depth(&mesh, &k, &pose);
    model.apply(&mut image, &mesh, &k, &pose, seed).unwrap();
    let errors: Vec<f64> = image
        .depth
        .iter()
        .filter(|&&d| d > 0.0)
        .map(|&d| f64::from(d) - f64::from(z))
        .collect();
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    assert!(mean.abs() < 1e-4, "biased noise: mean {mean}");
    (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[test]
fn realistic_noise_grows_with_the_square_of_depth() {
    let model = SensorModel::preset(NoisePreset::Realistic);
    let expected = |z: f64| {
        let s = model.depth_noise * z * z;
        (s * s + model.quantisation.powi(2) / 12.0).sqrt()
    };
    let s1 = measured_sigma(&model, 1.0, 1);
    let s2 = measured_sigma(&model, 2.0, 2);
    assert!((s1 / expected(1.0) - 1.0).abs() < 0.03, "σ(1 m) = {s1}");
    assert!((s2 / expected(2.0) - 1.0).abs() < 0.03, "σ(2 m) = {s2}");
    // Quadratic: doubling the distance quadruples σ (quantisation shaves a little off).
    assert!((s2 / s1 / 4.0 - 1.0).abs() < 0.05, "ratio {}", s2 / s1);
}

#[test]
fn dropout_fraction_matches_the_probability() {
    let model = SensorModel {
        dropout: 0.1,
        ..SensorModel::default()
    };
    let (mesh, k) = (wall(1.0), vga());
    let pose = Pose::new(Isometry3::identity());
    let mut image = render_depth(&mesh, &k, &pose);
    model.apply(&mut image, &mesh, &k, &pose, 3).unwrap();
    let lost = 1.0 - image.valid_count() as f64 / k.pixel_count() as f64;
    // Standard error sqrt(0.09 / 307200) ≈ 5e-4.
    assert!((lost - 0.1).abs() < 0.003, "dropped {lost}");
    assert!(image.depth.iter().all(|&d| d == 0.0 || d == 1.0));
    assert!(image
        .depth
        .iter()
        .zip(&image.triangle)
        .all(|(&d, &t)| (d == 0.0) == (t == DepthImage::NO_TRIANGLE)));
}

#[test]
fn grazing_surfaces_are_dropped() {
    let k = Intrinsics::default();
    let pose = Pose::new(Isometry3::identity());
    let model = SensorModel {
        grazing_angle_deg: 75.0,
        ..SensorModel::default()
    };
    // A plane through (0, 0, 2) tilted by `deg` about the camera's x axis.
    let tilted = |deg: f64| {
        let t = deg.to_radians();
        let (a, b) = (
            [40.0f32, 0.0, 0.0],
            [0.0, (40.0 * t.cos()) as f32, (40.0 * t.sin()) as f32],
        );
        let origin = [0, 1, 2].map(|d| [0.0, 0.0, 2.0][d] - 0.5 * (a[d] + b[d]));
        grid_patch(origin, a, b, 2)
    };
    let steep = tilted(84.0);
    let clean = render_depth(&steep, &k, &pose);
    let mut image = clean.clone();
    model.apply(&mut image, &steep, &k, &pose, 0).unwrap();
    // Per pixel, the analytic angle between the plane normal and the view ray decides.
    let t = 84f64.to_radians();
    let normal = [0.0, -t.sin(), t.cos()];
    let (mut dropped, mut kept) = (0, 0);
    for v in 0..k.height {
        for u in 0..k.width {
            let i = clean.index(u, v);
            if clean.depth[i] == 0.0 {
                continue;
            }
            let ray = unit(k.unproject(f64::from(u), f64::from(v), 1.0));
            let angle = dot(normal, ray).abs().acos().to_degrees();
            let survived = image.depth[i] > 0.0;
            if angle > 75.0 + 1e-6 {
                assert!(!survived, "({u}, {v}) at {angle:.1}° kept");
                dropped += 1;
            } else if angle < 75.0 - GRAZING_RAMP_DEG {
                assert!(survived, "({u}, {v}) at {angle:.1}° dropped");
                kept += 1;
            }
        }
    }
    assert!(
        dropped > 1000 && kept > 1000,
        "{dropped} dropped, {kept} kept"
    );
    let gentle = tilted(20.0);
    let mut image2 = render_depth(&gentle, &k, &pose);
    let before = image2.valid_count();
    model.apply(&mut image2, &gentle, &k, &pose, 0).unwrap();
    assert_eq!(image2.valid_count(), before, "a gentle slope loses nothing");
}

#[test]
fn edge_dropout_removes_silhouette_pixels_only() {
    let mesh = sphere(1.0);
    let k = Intrinsics::default();
    let pose = looking_at_origin([0.0, 3.0, 0.0]);
    let clean = render_depth(&mesh, &k, &pose);
    let mut image = clean.clone();
    let model = SensorModel {
        edge_dropout: 1.0,
        ..SensorModel::default()
    };
    model.apply(&mut image, &mesh, &k, &pose, 0).unwrap();
    let lost = clean.valid_count() - image.valid_count();
    // About the disc's perimeter (2π · 35.4 ≈ 222 px, up to twice that on a pixel grid).
    assert!((150..500).contains(&lost), "{lost} edge pixels");
    let w = k.width as usize;
    // Dropped pixels are at the limb: next to the background, or where the sphere's depth
    // changes by more than the threshold per pixel (within ~2 px of the silhouette).
    let near_background = |i: usize| {
        let (u, v) = ((i % w) as i64, (i / w) as i64);
        (-2i64..=2).any(|dv| {
            (-2i64..=2).any(|du| clean.depth[((v + dv) * w as i64 + u + du) as usize] == 0.0)
        })
    };
    for i in 0..clean.depth.len() {
        if clean.depth[i] > 0.0 && image.depth[i] == 0.0 {
            assert!(near_background(i), "interior pixel {i} dropped");
        }
    }
}

#[test]
fn sensor_model_is_deterministic_for_a_seed() {
    let mesh = sphere(1.0);
    let k = Intrinsics::default();
    let pose = looking_at_origin([2.0, -1.0, 2.0]);
    let model = SensorModel::preset(NoisePreset::Realistic);
    let run = |seed| {
        let mut image = render_depth(&mesh, &k, &pose);
        model.apply(&mut image, &mesh, &k, &pose, seed).unwrap();
        image
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9), run(10));
}

// ---------------------------------------------------------------- scan

#[test]
fn scan_is_deterministic_and_independent_of_threads() {
    let mesh = sphere(0.5);
    let config = ScanConfig {
        sensor: SensorModel::preset(NoisePreset::Realistic),
        seed: 42,
        ..ScanConfig::default()
    };
    let a = scan(&mesh, &config).unwrap();
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = single.install(|| scan(&mesh, &config).unwrap());
    assert_eq!(a, b);
    assert_eq!(a.len(), 8);
    let c = scan(&mesh, &ScanConfig { seed: 43, ..config }).unwrap();
    assert_ne!(a, c);
    // Views differ from each other, and every point is near the sphere, in the object frame.
    assert_ne!(a[0].pose, a[1].pose);
    for view in &a {
        assert!(view.cloud.len() > 1000);
        for p in &view.cloud.points {
            assert!((norm(f64p(*p)) - 0.5).abs() < 0.02, "{p:?}");
        }
    }
}

#[test]
fn scan_off_equals_render_and_back_project() {
    let mesh = aa_box([0.3, 0.2, 0.1], 2);
    let config = ScanConfig {
        views: 3,
        seed: 1,
        distance: Some(1.5),
        ..ScanConfig::default()
    };
    let views = scan(&mesh, &config).unwrap();
    let poses = random_poses(3, 1.5, 1).unwrap();
    for (view, pose) in views.iter().zip(&poses) {
        assert_eq!(view.pose, *pose);
        let image = render_depth(&mesh, &config.intrinsics, pose);
        assert_eq!(view.cloud, back_project(&image, &config.intrinsics, pose));
    }
}

#[test]
fn scan_rejects_bad_configs() {
    let mesh = sphere(1.0);
    assert!(scan(
        &mesh,
        &ScanConfig {
            views: 0,
            ..ScanConfig::default()
        }
    )
    .is_err());
    assert!(scan(&TriMesh::default(), &ScanConfig::default()).is_err());
    assert!(scan(
        &mesh,
        &ScanConfig {
            distance: Some(-1.0),
            ..ScanConfig::default()
        }
    )
    .is_err());
    let bad_k = Intrinsics {
        fx: 0.0,
        ..Intrinsics::default()
    };
    assert!(scan(
        &mesh,
        &ScanConfig {
            intrinsics: bad_k,
            ..ScanConfig::default()
        }
    )
    .is_err());
}

#[test]
fn elevation_band_keeps_cameras_upright_inside_the_band() {
    let band = Viewpoints::Elevation {
        up: [0.0, 0.0, 2.0],
        min_deg: 10.0,
        max_deg: 60.0,
    };
    let poses = sample_poses(&band, 2000, 1.5, 3).unwrap();
    assert_eq!(poses, sample_poses(&band, 2000, 1.5, 3).unwrap());
    let mut low_half = 0;
    for p in &poses {
        let eye = p.eye();
        assert!((norm(eye) - 1.5).abs() < 1e-9);
        let elev = (eye[2] / 1.5).asin().to_degrees();
        assert!((10.0 - 1e-9..=60.0 + 1e-9).contains(&elev), "{elev}");
        // Upright: the image's up (camera −y) has a positive world-z component, and the
        // camera's x axis is horizontal (no roll).
        let r = p.camera_to_object.rotation;
        let x_axis = r * nalgebra::Vector3::x();
        let y_axis = r * nalgebra::Vector3::y();
        assert!(x_axis.z.abs() < 1e-9, "rolled: {x_axis:?}");
        assert!(y_axis.z < 0.0);
        // The optical axis points at the origin.
        let f = p.forward();
        assert!(dot(unit(eye), f) < -1.0 + 1e-9);
        if elev < 35.0 {
            low_half += 1;
        }
    }
    // Uniform by area: the share below 35° is (sin35 − sin10)/(sin60 − sin10) ≈ 0.58.
    let expected = ((35f64.to_radians().sin() - 10f64.to_radians().sin())
        / (60f64.to_radians().sin() - 10f64.to_radians().sin()))
        * 2000.0;
    assert!((f64::from(low_half) - expected).abs() < 5.0 * (expected * 0.42).sqrt());
    for bad in [
        Viewpoints::Elevation {
            up: [0.0; 3],
            min_deg: 0.0,
            max_deg: 10.0,
        },
        Viewpoints::Elevation {
            up: [0.0, 0.0, 1.0],
            min_deg: 20.0,
            max_deg: 10.0,
        },
        Viewpoints::Elevation {
            up: [0.0, 0.0, 1.0],
            min_deg: -95.0,
            max_deg: 10.0,
        },
    ] {
        assert!(sample_poses(&bad, 1, 1.0, 0).is_err());
    }
    assert_eq!(
        sample_poses(&Viewpoints::Sphere, 5, 2.0, 9).unwrap(),
        random_poses(5, 2.0, 9).unwrap()
    );
}

#[test]
fn scan_in_place_orbits_the_mesh_centre_and_reports_its_own_frame() {
    let offset = [3.0f32, -2.0, 10.0];
    let mut moved = sphere(0.5);
    moved.map_vertices(|v| [v[0] + offset[0], v[1] + offset[1], v[2] + offset[2]]);
    let config = ScanConfig {
        views: 4,
        seed: 5,
        ..ScanConfig::default()
    };
    let here = scan(&sphere(0.5), &config).unwrap();
    let there = scan_in_place(&moved, &config).unwrap();
    for (a, b) in here.iter().zip(&there) {
        // The same views up to the float shift (a pixel or two on the silhouette may flip).
        let (na, nb) = (a.cloud.len() as f64, b.cloud.len() as f64);
        assert!((na - nb).abs() <= 0.01 * na, "{na} vs {nb}");
        for q in &b.cloud.points {
            let r = norm([0, 1, 2].map(|d| f64::from(q[d] - offset[d])));
            assert!((r - 0.5).abs() < 2e-3, "{r}");
        }
        let (ea, eb) = (a.pose.eye(), b.pose.eye());
        for d in 0..3 {
            assert!(
                (ea[d] + f64::from(offset[d]) - eb[d]).abs() < 1e-5,
                "the tessellated sphere is centred to ~1e-6"
            );
        }
        // Only the translation moves.
        assert_eq!(
            a.pose.camera_to_object.rotation,
            b.pose.camera_to_object.rotation
        );
    }
}

// ---------------------------------------------------------------- mesh units

/// RMS of `|p| − r` over every view: the sensor's error on a sphere of radius `r`.
fn radial_rms(views: &[View], r: f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in views {
        for p in &v.cloud.points {
            sum += (norm(f64p(*p)) - r).powi(2);
            n += 1;
        }
    }
    (sum / n as f64).sqrt()
}

#[test]
fn a_millimetre_mesh_gets_the_noise_of_its_metre_twin_in_its_own_units() {
    let realistic = ScanConfig {
        views: 4,
        sensor: SensorModel::preset(NoisePreset::Realistic),
        seed: 11,
        ..ScanConfig::default()
    };
    // A 10 cm ball in metres, and the same ball in millimetres.
    let metres = scan(&sphere(0.1), &realistic).unwrap();
    let mm = scan(
        &sphere(100.0),
        &ScanConfig {
            units: MeshUnits::MILLIMETRES,
            ..realistic
        },
    )
    .unwrap();
    let (e_m, e_mm) = (radial_rms(&metres, 0.1), radial_rms(&mm, 100.0));
    // The same relative error (1 mm quantisation, σ(z)), the mm scan in mm: noise on the mm
    // numbers as if they were metres would be σ ≈ 66 "mm" at this range, 100× this.
    assert!(e_m > 1e-4 && e_m < 2e-3, "{e_m}");
    assert!(
        (e_mm / 1000.0 / e_m - 1.0).abs() < 0.2,
        "{e_mm} mm vs {e_m} m"
    );
    for (a, b) in metres.iter().zip(&mm) {
        let (na, nb) = (a.cloud.len() as f64, b.cloud.len() as f64);
        assert!((na - nb).abs() <= 0.02 * na, "{na} vs {nb}");
        // Poses in the mesh's units too: the camera stands 1000× as far in mm.
        let ratio = norm(b.pose.eye()) / norm(a.pose.eye());
        assert!((ratio - 1000.0).abs() < 1e-3, "{ratio}");
    }
}

#[test]
fn unstated_units_refuse_a_mesh_implausible_in_metres() {
    let realistic = ScanConfig {
        views: 2,
        sensor: SensorModel::preset(NoisePreset::Realistic),
        ..ScanConfig::default()
    };
    // A 20 cm ball "in metres" is fine; the same ball in mm (diagonal 346) is not.
    assert!(scan(&sphere(0.1), &realistic).is_ok());
    let err = scan(&sphere(100.0), &realistic).unwrap_err();
    assert!(
        matches!(err, Error::InvalidArgument { name: "units", .. }),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("346.") && msg.contains("--units") && msg.contains("mm"),
        "{msg}"
    );
    // Too small for metres as well (a 2 mm bead).
    assert!(scan(&sphere(0.001), &realistic).is_err());
    // With the sensor off the unit changes nothing, so nothing is checked.
    assert!(scan(
        &sphere(100.0),
        &ScanConfig {
            views: 2,
            ..ScanConfig::default()
        }
    )
    .is_ok());
    // A stated unit is taken as given, even metres for a 350 m object.
    let stated = ScanConfig {
        units: MeshUnits::METRES,
        ..realistic
    };
    assert!(scan(&sphere(100.0), &stated).is_ok());
    let bad = ScanConfig {
        units: MeshUnits::MetresPerUnit(0.0),
        ..realistic
    };
    assert!(scan(&sphere(0.1), &bad).is_err());
}

#[test]
fn mesh_units_parse_and_name() {
    for (text, want, name) in [
        ("m", MeshUnits::METRES, "m"),
        ("CM", MeshUnits::CENTIMETRES, "cm"),
        (" mm ", MeshUnits::MILLIMETRES, "mm"),
        ("0.0254", MeshUnits::MetresPerUnit(0.0254), "0.0254 m"),
    ] {
        let u = MeshUnits::parse(text).unwrap();
        assert_eq!(u, want);
        assert_eq!(u.name(), name);
    }
    assert_eq!(MeshUnits::Unstated.metres_per_unit(), 1.0);
    for bad in ["", "feet", "0", "-0.001", "inf", "nan"] {
        assert!(MeshUnits::parse(bad).is_err(), "{bad}");
    }
}
