//! Building blocks for the procedural shapes: surfaces of revolution, open vessels, rounded
//! boxes, cylinders between points, swept tubes, tori, deformed spheres and the rigid or
//! smooth deformations that place them.
//!
//! Every block returns a *closed* surface (every edge shared by exactly two triangles) wound
//! counter-clockwise seen from outside, so its signed volume is positive; the only exception is
//! [`revolve`] with a profile whose ends are off the axis and `closed_loop = false`, which the
//! shapes never use. Units are metres; a block is built around the origin and then moved.

use std::collections::HashMap;
use std::f32::consts::{PI, TAU};

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::cloud::Point3;
use crate::mesh::TriMesh;

/// A profile point `[r, z]`: distance from the z axis and height, metres.
pub type ProfilePoint = [f32; 2];

/// A profile radius at or below this is on the axis: the ring collapses to one pole vertex.
const AXIS_EPS: f32 = 1e-7;

/// Consecutive profile points closer than this are merged (they would make zero-area rings).
const MERGE_EPS: f32 = 1e-6;

// ---------------------------------------------------------------------------------------------
// Small vector helpers (f32, xyz).
// ---------------------------------------------------------------------------------------------

/// `a + b`.
#[must_use]
pub fn add(a: Point3, b: Point3) -> Point3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[must_use]
pub fn sub(a: Point3, b: Point3) -> Point3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a * s`.
#[must_use]
pub fn scale(a: Point3, s: f32) -> Point3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Dot product.
#[must_use]
pub fn dot(a: Point3, b: Point3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product `a × b`.
#[must_use]
pub fn cross(a: Point3, b: Point3) -> Point3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean length.
#[must_use]
pub fn norm(a: Point3) -> f32 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `+z` for a zero vector (callers never pass one on purpose).
#[must_use]
pub fn normalize(a: Point3) -> Point3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// A unit vector perpendicular to the unit vector `d`, chosen from the world axis least
/// aligned with `d` so it is well conditioned for every direction.
#[must_use]
pub fn perpendicular(d: Point3) -> Point3 {
    let helper = if d[0].abs() < 0.6 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    normalize(cross(d, helper))
}

// ---------------------------------------------------------------------------------------------
// Profiles.
// ---------------------------------------------------------------------------------------------

/// A growing revolve profile that skips points coinciding with the previous one, so curve
/// pieces can be appended end to end without duplicating their shared point.
#[derive(Debug, Default, Clone)]
pub struct Profile {
    /// The points so far, `[r, z]` in metres.
    pub points: Vec<ProfilePoint>,
}

impl Profile {
    /// An empty profile.
    #[must_use]
    pub fn new() -> Self {
        Profile::default()
    }

    /// Appends `[r, z]` unless it coincides with the last point; `r` is clamped to `>= 0`.
    pub fn push(&mut self, r: f32, z: f32) {
        let p = [r.max(0.0), z];
        if let Some(last) = self.points.last() {
            if (last[0] - p[0]).abs() < MERGE_EPS && (last[1] - p[1]).abs() < MERGE_EPS {
                return;
            }
        }
        self.points.push(p);
    }

    /// Appends `f(t)` for `steps` values of `t` in `(0, 1]` (the start is assumed to be the
    /// current last point).
    pub fn curve(&mut self, steps: usize, f: impl Fn(f32) -> ProfilePoint) {
        let steps = steps.max(1);
        for i in 1..=steps {
            let [r, z] = f(i as f32 / steps as f32);
            self.push(r, z);
        }
    }

    /// Appends a straight line from the last point to `[r, z]` in `steps` pieces.
    pub fn line_to(&mut self, r: f32, z: f32, steps: usize) {
        let [r0, z0] = self.points.last().copied().unwrap_or([r, z]);
        self.curve(steps, |t| [r0 + (r - r0) * t, z0 + (z - z0) * t]);
    }
}

// ---------------------------------------------------------------------------------------------
// Surfaces of revolution.
// ---------------------------------------------------------------------------------------------

/// Surface of revolution of a `[r, z]` profile about the z axis, `segments` around.
///
/// A profile point with `r = 0` becomes a single pole vertex, so a profile that starts and
/// ends on the axis gives a closed surface (caps included: e.g. `(0,0) → (R,0) → (R,h) → (0,h)`
/// is a capped cylinder). With `closed_loop` the last point connects back to the first, for
/// ring-shaped solids (a torus, a lamp-shade shell) whose profile never touches the axis.
///
/// Orientation: the outside is on the right of the profile's direction of travel in the
/// `(r, z)` half-plane (going up along `+z` at `r > 0` faces `+r`; going outward at the bottom
/// faces `-z`). Two consecutive points must not both lie on the axis.
#[must_use]
pub fn revolve(profile: &[ProfilePoint], segments: usize, closed_loop: bool) -> TriMesh {
    let segments = segments.max(3);
    let mut vertices = Vec::new();
    // For each profile point: first vertex index and whether it is a pole.
    let mut rings: Vec<(u32, bool)> = Vec::with_capacity(profile.len());
    for &[r, z] in profile {
        let start = vertices.len() as u32;
        if r <= AXIS_EPS {
            vertices.push([0.0, 0.0, z]);
            rings.push((start, true));
        } else {
            for j in 0..segments {
                let theta = TAU * j as f32 / segments as f32;
                vertices.push([r * theta.cos(), r * theta.sin(), z]);
            }
            rings.push((start, false));
        }
    }
    let index = |ring: (u32, bool), j: usize| -> u32 {
        if ring.1 {
            ring.0
        } else {
            ring.0 + (j % segments) as u32
        }
    };
    let n = rings.len();
    let pairs = if closed_loop { n } else { n.saturating_sub(1) };
    let mut triangles = Vec::with_capacity(pairs * segments * 2);
    for i in 0..pairs {
        let (lo, hi) = (rings[i], rings[(i + 1) % n]);
        if lo.1 && hi.1 {
            continue; // a segment along the axis sweeps no surface
        }
        for j in 0..segments {
            let (a, b) = (index(lo, j), index(lo, j + 1));
            let (c, d) = (index(hi, j + 1), index(hi, j));
            if !lo.1 {
                triangles.push([a, b, c]);
            }
            if !hi.1 {
                triangles.push([a, c, d]);
            }
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

/// Outward unit normal in the `(r, z)` plane of each point of an open polyline, by central
/// differences (the outside is on the right of the direction of travel, as in [`revolve`]).
#[must_use]
pub fn profile_normals(points: &[ProfilePoint]) -> Vec<ProfilePoint> {
    let n = points.len();
    (0..n)
        .map(|i| {
            let prev = points[i.saturating_sub(1)];
            let next = points[(i + 1).min(n - 1)];
            let (dr, dz) = (next[0] - prev[0], next[1] - prev[1]);
            let len = (dr * dr + dz * dz).sqrt().max(f32::MIN_POSITIVE);
            [dz / len, -dr / len]
        })
        .collect()
}

/// An open vessel (cup, mug, bowl) as one closed solid with a real wall: outer wall, a rounded
/// rim, inner wall and an inner floor, so a camera looking in sees the inside.
///
/// `outer` runs from the outer bottom edge (at `z = 0`, `r > 0`) up to the outer rim; the
/// bottom disc closes it at `z = 0`. The inner wall is `outer` offset inward by `wall` along
/// the profile normal and cut at the floor height `floor` (the bottom thickness).
#[must_use]
pub fn open_vessel(outer: &[ProfilePoint], wall: f32, floor: f32, segments: usize) -> TriMesh {
    let inner = offset_inward(outer, wall);
    let mut profile = Profile::new();
    profile.push(0.0, 0.0);
    for p in outer {
        profile.push(p[0], p[1]);
    }
    // Rounded lip: one point above the middle of the wall top.
    let (rim_out, rim_in) = (outer[outer.len() - 1], inner[inner.len() - 1]);
    const LIP_RISE: f32 = 0.35; // fraction of the wall thickness the lip bulges above the rim
    profile.push(
        0.5 * (rim_out[0] + rim_in[0]),
        rim_out[1].max(rim_in[1]) + LIP_RISE * wall,
    );
    // Inner wall from the rim down to where it crosses the floor height.
    let mut last = rim_in;
    let mut floor_z = None;
    for p in inner.iter().rev() {
        if p[1] < floor {
            let t = (last[1] - floor) / (last[1] - p[1]);
            profile.push(last[0] + t * (p[0] - last[0]), floor);
            floor_z = Some(floor);
            break;
        }
        profile.push(p[0], p[1]);
        last = *p;
    }
    profile.push(0.0, floor_z.unwrap_or(last[1]));
    revolve(&profile.points, segments, false)
}

/// `points` offset by `distance` against their [`profile_normals`] (inward for a wall).
#[must_use]
pub fn offset_inward(points: &[ProfilePoint], distance: f32) -> Vec<ProfilePoint> {
    points
        .iter()
        .zip(profile_normals(points))
        .map(|(p, n)| [p[0] - distance * n[0], p[1] - distance * n[1]])
        .collect()
}

/// A capped cylinder (or cone frustum, radii `r0` at `a` and `r1` at `b`) from `a` to `b`.
#[must_use]
pub fn cylinder_between(a: Point3, b: Point3, r0: f32, r1: f32, segments: usize) -> TriMesh {
    let length = norm(sub(b, a));
    let profile = [[0.0, 0.0], [r0, 0.0], [r1, length], [0.0, length]];
    let mut mesh = revolve(&profile, segments, false);
    align_z(&mut mesh, a, normalize(sub(b, a)));
    mesh
}

/// A torus about the z axis: tube of radius `minor` at distance `major` from the axis,
/// `segments` around the axis and `sides` around the tube.
#[must_use]
pub fn torus(major: f32, minor: f32, segments: usize, sides: usize) -> TriMesh {
    // Going round the cross-section counter-clockwise in (r, z) keeps the outside on the right.
    let profile: Vec<ProfilePoint> = (0..sides.max(3))
        .map(|k| {
            let phi = TAU * k as f32 / sides.max(3) as f32;
            [major + minor * phi.cos(), minor * phi.sin()]
        })
        .collect();
    revolve(&profile, segments, true)
}

/// A closed tube of radius `radius` swept along the polyline `path` (at least two points),
/// `sides` around, with flat end caps. Frames are parallel-transported so the tube does not
/// twist.
#[must_use]
pub fn sweep_tube(path: &[Point3], radius: f32, sides: usize) -> TriMesh {
    let sides = sides.max(3);
    let n = path.len();
    if n < 2 {
        return TriMesh::default();
    }
    let tangent = |k: usize| normalize(sub(path[(k + 1).min(n - 1)], path[k.saturating_sub(1)]));
    let mut vertices = Vec::with_capacity(n * sides + 2);
    let mut normal = perpendicular(tangent(0));
    for (k, &p) in path.iter().enumerate() {
        let t = tangent(k);
        // Parallel transport: remove the component along the new tangent.
        normal = normalize(sub(normal, scale(t, dot(normal, t))));
        let binormal = cross(t, normal);
        for j in 0..sides {
            let theta = TAU * j as f32 / sides as f32;
            let offset = add(
                scale(normal, radius * theta.cos()),
                scale(binormal, radius * theta.sin()),
            );
            vertices.push(add(p, offset));
        }
    }
    let (start_cap, end_cap) = (vertices.len() as u32, vertices.len() as u32 + 1);
    vertices.push(path[0]);
    vertices.push(path[n - 1]);
    let at = |k: usize, j: usize| (k * sides + j % sides) as u32;
    let mut triangles = Vec::with_capacity(2 * n * sides);
    for k in 0..n - 1 {
        for j in 0..sides {
            triangles.push([at(k, j), at(k, j + 1), at(k + 1, j + 1)]);
            triangles.push([at(k, j), at(k + 1, j + 1), at(k + 1, j)]);
        }
    }
    for j in 0..sides {
        triangles.push([start_cap, at(0, j + 1), at(0, j)]);
        triangles.push([end_cap, at(n - 1, j), at(n - 1, j + 1)]);
    }
    TriMesh {
        vertices,
        triangles,
    }
}

/// Grid coordinates along one axis of a rounded box: `band` steps across each rounded band
/// and `flat` steps across the flat middle.
fn box_axis_coords(half: f32, radius: f32, band: usize, flat: usize) -> Vec<f32> {
    let flat = flat.max(1);
    if radius <= 0.0 || band == 0 {
        return (0..=flat)
            .map(|i| -half + 2.0 * half * i as f32 / flat as f32)
            .collect();
    }
    let core = half - radius;
    let mut coords = Vec::with_capacity(2 * band + flat + 1);
    coords.extend((0..band).map(|i| -half + radius * i as f32 / band as f32));
    coords.extend((0..flat).map(|i| -core + 2.0 * core * i as f32 / flat as f32));
    coords.extend((0..=band).map(|i| core + radius * i as f32 / band as f32));
    coords
}

/// A box of half-extents `half` centred at the origin with edges and corners rounded to
/// `radius` (clamped below the smallest half-extent; `0` gives sharp edges).
///
/// `band` is the number of grid steps across each rounded band, `flat[axis]` the number across
/// the flat part of each axis; [`steps_for`] picks `flat` from a target cell size.
#[must_use]
pub fn rounded_box(half: Point3, radius: f32, band: usize, flat: [usize; 3]) -> TriMesh {
    const MAX_RADIUS_FRACTION: f32 = 0.9; // keep a flat middle so grid lines stay distinct
    let min_half = half[0].min(half[1]).min(half[2]);
    let radius = radius.clamp(0.0, MAX_RADIUS_FRACTION * min_half);
    let band = if radius > 0.0 { band } else { 0 };
    let coords: [Vec<f32>; 3] = [0, 1, 2].map(|a| box_axis_coords(half[a], radius, band, flat[a]));
    let core = half.map(|h| h - radius);
    let mut vertices = Vec::new();
    let mut ids: HashMap<[usize; 3], u32> = HashMap::new();
    let mut vertex = |g: [usize; 3]| -> u32 {
        *ids.entry(g).or_insert_with(|| {
            let q = [0, 1, 2].map(|a| coords[a][g[a]]);
            let c = [0, 1, 2].map(|a| q[a].clamp(-core[a], core[a]));
            let d = sub(q, c);
            let len = norm(d);
            let p = if len > 0.0 && radius > 0.0 {
                add(c, scale(d, radius / len))
            } else {
                q
            };
            vertices.push(p);
            (vertices.len() - 1) as u32
        })
    };
    let mut triangles = Vec::new();
    // (normal axis, side, u axis, v axis) with u × v pointing outward.
    let faces = [
        (0, true, 1, 2),
        (0, false, 2, 1),
        (1, true, 2, 0),
        (1, false, 0, 2),
        (2, true, 0, 1),
        (2, false, 1, 0),
    ];
    for (axis, positive, u, v) in faces {
        let fixed = if positive { coords[axis].len() - 1 } else { 0 };
        let (nu, nv) = (coords[u].len(), coords[v].len());
        let grid = |i: usize, j: usize| {
            let mut g = [0usize; 3];
            g[axis] = fixed;
            g[u] = i;
            g[v] = j;
            g
        };
        for i in 0..nu - 1 {
            for j in 0..nv - 1 {
                let a = vertex(grid(i, j));
                let b = vertex(grid(i + 1, j));
                let c = vertex(grid(i + 1, j + 1));
                let d = vertex(grid(i, j + 1));
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}

/// Number of flat grid steps for a length: about one per `cell` metres, at least 1, at most
/// `max`.
#[must_use]
pub fn steps_for(length: f32, cell: f32, max: usize) -> usize {
    ((length / cell).round() as usize).clamp(1, max)
}

/// A rounded box spanning the axis-aligned corners `min`..`max`, grid cells about `cell`
/// metres, `band` steps across each rounded edge.
#[must_use]
pub fn rounded_box_between(
    min: Point3,
    max: Point3,
    radius: f32,
    band: usize,
    cell: f32,
) -> TriMesh {
    const MAX_FLAT_STEPS: usize = 24;
    let half = [0, 1, 2].map(|a| 0.5 * (max[a] - min[a]));
    let flat = half.map(|h| steps_for(2.0 * h, cell, MAX_FLAT_STEPS));
    let mut mesh = rounded_box(half, radius, band, flat);
    let centre = [0, 1, 2].map(|a| 0.5 * (max[a] + min[a]));
    translate(&mut mesh, centre);
    mesh
}

/// A unit sphere as a closed surface of revolution with `rings` latitude steps (poles on the
/// z axis) and `segments` around.
#[must_use]
pub fn unit_sphere(rings: usize, segments: usize) -> TriMesh {
    let rings = rings.max(2);
    let profile: Vec<ProfilePoint> = (0..=rings)
        .map(|i| {
            let phi = PI * i as f32 / rings as f32;
            if i == 0 || i == rings {
                [0.0, -phi.cos()] // exactly on the axis: poles
            } else {
                [phi.sin(), -phi.cos()]
            }
        })
        .collect();
    revolve(&profile, segments, false)
}

/// Radial distance of the superellipsoid `(|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1)
/// = 1` along the unit direction `d`. `e = 1` is an ellipsoid; `e < 1` squarer, `e > 1`
/// pinched.
#[must_use]
pub fn superellipsoid_radius(d: Point3, radii: Point3, e1: f32, e2: f32) -> f32 {
    let xy = (d[0] / radii[0]).abs().powf(2.0 / e2) + (d[1] / radii[1]).abs().powf(2.0 / e2);
    let f = xy.powf(e2 / e1) + (d[2] / radii[2]).abs().powf(2.0 / e1);
    // F is homogeneous of degree 2/e1 along a ray, so F(s d) = 1 at s = F(d)^(-e1/2).
    f.max(f32::MIN_POSITIVE).powf(-0.5 * e1)
}

/// A superellipsoid (see [`superellipsoid_radius`]) with its surface pushed radially by
/// `1 + noise(d)`; keep `|noise| < 1` so the shape stays star-shaped and the winding valid.
#[must_use]
pub fn blob(
    radii: Point3,
    e1: f32,
    e2: f32,
    noise: &SmoothNoise,
    rings: usize,
    segments: usize,
) -> TriMesh {
    let mut mesh = unit_sphere(rings, segments);
    mesh.map_vertices(|v| {
        let d = normalize(v);
        scale(
            d,
            superellipsoid_radius(d, radii, e1, e2) * (1.0 + noise.eval(d)),
        )
    });
    mesh
}

/// Smooth low-frequency noise on directions (or any point): a sum of random plane waves
/// `Σ a_k sin(w_k · p + φ_k)`, bounded by the sum of the amplitudes.
#[derive(Debug, Clone, Default)]
pub struct SmoothNoise {
    waves: Vec<(Point3, f32, f32)>,
}

impl SmoothNoise {
    /// No noise (evaluates to 0).
    #[must_use]
    pub fn none() -> Self {
        SmoothNoise::default()
    }

    /// `count` waves with frequencies `|w|` uniform in `freq` (radians per unit) and random
    /// directions and phases; amplitudes share `amplitude` so `|noise| <= amplitude`.
    #[must_use]
    pub fn random(rng: &mut ChaCha8Rng, count: usize, freq: (f32, f32), amplitude: f32) -> Self {
        let each = amplitude / count.max(1) as f32;
        let waves = (0..count)
            .map(|_| {
                let dir = random_unit(rng);
                let f = rng.random_range(freq.0..=freq.1);
                (scale(dir, f), rng.random_range(0.0..TAU), each)
            })
            .collect();
        SmoothNoise { waves }
    }

    /// The noise value at `p`.
    #[must_use]
    pub fn eval(&self, p: Point3) -> f32 {
        self.waves
            .iter()
            .map(|&(w, phase, a)| a * (dot(w, p) + phase).sin())
            .sum()
    }
}

/// A uniformly random unit vector.
#[must_use]
pub fn random_unit(rng: &mut ChaCha8Rng) -> Point3 {
    let z: f32 = rng.random_range(-1.0..=1.0);
    let phi: f32 = rng.random_range(0.0..TAU);
    let s = (1.0 - z * z).max(0.0).sqrt();
    [s * phi.cos(), s * phi.sin(), z]
}

// ---------------------------------------------------------------------------------------------
// Placement and smooth deformations (all orientation-preserving).
// ---------------------------------------------------------------------------------------------

/// Moves every vertex by `t`.
pub fn translate(mesh: &mut TriMesh, t: Point3) {
    mesh.map_vertices(|v| add(v, t));
}

/// Rotates about the axis through `pivot` parallel to x by `angle` radians (right-hand rule).
pub fn rotate_x(mesh: &mut TriMesh, pivot: Point3, angle: f32) {
    let (s, c) = angle.sin_cos();
    mesh.map_vertices(|v| {
        let p = sub(v, pivot);
        add(pivot, [p[0], c * p[1] - s * p[2], s * p[1] + c * p[2]])
    });
}

/// Rotates about the axis through `pivot` parallel to y by `angle` radians (right-hand rule).
pub fn rotate_y(mesh: &mut TriMesh, pivot: Point3, angle: f32) {
    let (s, c) = angle.sin_cos();
    mesh.map_vertices(|v| {
        let p = sub(v, pivot);
        add(pivot, [c * p[0] + s * p[2], p[1], -s * p[0] + c * p[2]])
    });
}

/// Rotates about the axis through `pivot` parallel to z by `angle` radians (right-hand rule).
pub fn rotate_z(mesh: &mut TriMesh, pivot: Point3, angle: f32) {
    let (s, c) = angle.sin_cos();
    mesh.map_vertices(|v| {
        let p = sub(v, pivot);
        add(pivot, [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])
    });
}

/// Maps the mesh's frame so its `+z` axis points along the unit vector `dir` and its origin
/// lands on `origin` (a rotation, so the winding stays outward).
pub fn align_z(mesh: &mut TriMesh, origin: Point3, dir: Point3) {
    let u = perpendicular(dir);
    let v = cross(dir, u); // u × v = dir: a right-handed frame
    mesh.map_vertices(|p| {
        add(
            origin,
            add(add(scale(u, p[0]), scale(v, p[1])), scale(dir, p[2])),
        )
    });
}

/// Bends the mesh in the x–z plane about a centre of curvature `radius` above the origin: the
/// x axis becomes an arc curving up (a banana). Orientation-preserving while `z < radius`.
pub fn bend_x_up(mesh: &mut TriMesh, radius: f32) {
    mesh.map_vertices(|[x, y, z]| {
        let angle = x / radius;
        let arm = radius - z;
        [arm * angle.sin(), y, radius - arm * angle.cos()]
    });
}
