//! The z-buffer rasteriser behind [`render_depth`].
//!
//! Why a hand-written rasteriser rather than ray casting: the camera is a fixed pinhole with a
//! few hundred × a few hundred pixels, so projecting every triangle and filling the pixels it
//! covers costs O(triangles + covered pixels) with no acceleration structure to build. A BVH
//! ray caster (parry3d, embree bindings) would be a large dependency, build a tree per mesh and
//! cast one ray per pixel for the same image.
//!
//! How it stays exact and watertight:
//!
//! - **Depth** is not interpolated: each covered pixel's depth is the exact intersection of its
//!   pixel-centre ray with the triangle's plane, `z = k / (A·u + B·v + C)` (the plane equation in
//!   the camera frame divided through; `1/z` is affine in screen space). It is clamped to the
//!   triangle's own depth range so an edge-on triangle cannot produce a wild value.
//! - **Coverage** uses the sample-at-pixel-centre rule with the top-left tie rule, evaluated on
//!   vertex positions snapped to 1/256 pixel in integers: edge functions are exact, so two
//!   triangles sharing an edge cover every pixel centre along it exactly once — no cracks, no
//!   double hits.
//! - **Near plane**: triangles are clipped against `z = NEAR_PLANE` before projection (a
//!   triangle crossing the plane becomes a quad); points created on a shared edge are computed
//!   from the edge's endpoints in a canonical order, so both neighbours get bit-identical
//!   vertices and the clipped mesh stays watertight. Projected coordinates are then clipped to a
//!   guard band far outside the image so the integer arithmetic cannot overflow.
//! - **Both sides** of every triangle are drawn (no back-face culling): meshes from the wild
//!   have inconsistent winding, and the z-buffer keeps the nearest surface anyway.
//!
//! Parallelism: one render is single-threaded (a 160 × 120 view of a 16k-triangle mesh takes
//! about 1.5 ms on one core, 640 × 480 about 5 ms; `benches/camera.rs`), which is too little
//! work to split into tiles; [`scan`](super::scan) renders the views of an object in parallel
//! with rayon, and callers batch objects the same way.

use nalgebra::Point3 as NPoint3;

use super::{DepthImage, Intrinsics, Pose};
use crate::mesh::TriMesh;

/// Depth (metres along the optical axis) of the near clipping plane. Surfaces closer to the
/// camera than this are cut away.
pub const NEAR_PLANE: f64 = 1e-3;

/// Sub-pixel resolution of the snapped vertex positions: 2^8 = 256 steps per pixel.
const SUBPIXEL_BITS: u32 = 8;
const SUBPIXEL: f64 = (1u32 << SUBPIXEL_BITS) as f64;

/// Half-size of the guard band, pixels. Coordinates are clipped to `[−GUARD, GUARD]`, so
/// snapped values stay below 2^28 and edge-function products below 2^59: no i64 overflow.
const GUARD: f64 = (1u32 << 20) as f64;

/// Renders the depth image of `mesh` (object frame) seen by a camera with `intrinsics` at
/// `pose`.
///
/// Every pixel whose centre ray hits the mesh gets the depth `z` (metres along the optical
/// axis, camera frame) of the nearest hit and the index of the triangle hit; other pixels get
/// depth `0.0` and [`DepthImage::NO_TRIANGLE`]. Surfaces nearer than [`NEAR_PLANE`] are clipped.
/// Invalid intrinsics (see [`Intrinsics::validate`]) give an image with no returns.
#[must_use]
pub fn render_depth(mesh: &TriMesh, intrinsics: &Intrinsics, pose: &Pose) -> DepthImage {
    let mut image = DepthImage::empty(intrinsics.width, intrinsics.height);
    if intrinsics.validate().is_err() {
        return image;
    }
    let to_camera = pose.object_to_camera();
    let camera_vertices: Vec<[f64; 3]> = mesh
        .vertices
        .iter()
        .map(|v| {
            let p = NPoint3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            (to_camera * p).coords.into()
        })
        .collect();
    let mut raster = Raster {
        k: intrinsics,
        image: &mut image,
    };
    for (id, tri) in mesh.triangles.iter().enumerate() {
        let corners = tri.map(|i| camera_vertices[i as usize]);
        raster.draw_triangle(corners, id as u32);
    }
    image
}

/// A small fixed-capacity polygon (clipping a triangle by 1 + 4 planes adds at most 5 corners).
#[derive(Clone, Copy)]
struct Polygon<T: Copy + Default, const N: usize> {
    pts: [T; N],
    len: usize,
}

impl<T: Copy + Default, const N: usize> Polygon<T, N> {
    fn new() -> Self {
        Polygon {
            pts: [T::default(); N],
            len: 0,
        }
    }

    fn push(&mut self, p: T) {
        self.pts[self.len] = p;
        self.len += 1;
    }

    fn as_slice(&self) -> &[T] {
        &self.pts[..self.len]
    }
}

/// The exact depth of the triangle's plane along pixel-centre rays, clamped to its z range.
struct PlaneDepth {
    /// `z(u, v) = k / (a·u + b·v + c)`.
    k: f64,
    a: f64,
    b: f64,
    c: f64,
    z_min: f64,
    z_max: f64,
}

impl PlaneDepth {
    /// `None` for a degenerate triangle or one whose plane passes through the camera centre
    /// (seen exactly edge-on, it covers no area).
    fn new(tri: &[[f64; 3]; 3], k: &Intrinsics) -> Option<Self> {
        let [p, q, r] = *tri;
        let e1 = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let e2 = [r[0] - p[0], r[1] - p[1], r[2] - p[2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let offset = n[0] * p[0] + n[1] * p[1] + n[2] * p[2];
        if offset == 0.0 || !offset.is_finite() {
            return None;
        }
        // The ray through image point (u, v) is t · ((u − cx)/fx, (v − cy)/fy, 1) with z = t.
        let a = n[0] / k.fx;
        let b = n[1] / k.fy;
        let c = n[2] - a * k.cx - b * k.cy;
        Some(PlaneDepth {
            k: offset,
            a,
            b,
            c,
            z_min: 0.0,
            z_max: 0.0,
        })
    }

    fn depth(&self, u: f64, v: f64) -> f64 {
        (self.k / (self.a * u + self.b * v + self.c)).clamp(self.z_min, self.z_max)
    }
}

struct Raster<'a> {
    k: &'a Intrinsics,
    image: &'a mut DepthImage,
}

impl Raster<'_> {
    fn draw_triangle(&mut self, tri: [[f64; 3]; 3], id: u32) {
        if tri.iter().all(|p| p[2] < NEAR_PLANE) {
            return;
        }
        let Some(mut plane) = PlaneDepth::new(&tri, self.k) else {
            return;
        };
        let clipped = clip_near(&tri);
        if clipped.len < 3 {
            return;
        }
        let zs = clipped.as_slice().iter().map(|p| p[2]);
        plane.z_min = zs.clone().fold(f64::INFINITY, f64::min);
        plane.z_max = zs.fold(f64::NEG_INFINITY, f64::max);

        let mut screen: Polygon<[f64; 2], 10> = Polygon::new();
        for p in clipped.as_slice() {
            screen.push(self.k.project(*p));
        }
        let screen = clip_guard_band(screen);
        let mut snapped: Polygon<[i64; 2], 10> = Polygon::new();
        for p in screen.as_slice() {
            snapped.push(snap(*p));
        }
        let s = snapped.as_slice();
        // Fan triangulation of the convex polygon; its internal edges obey the same
        // top-left rule, so no pixel is covered twice or missed.
        for i in 1..s.len().saturating_sub(1) {
            self.fill([s[0], s[i], s[i + 1]], &plane, id);
        }
    }

    /// Fills the pixel centres inside a snapped triangle, depth-testing each.
    fn fill(&mut self, mut v: [[i64; 2]; 3], plane: &PlaneDepth, id: u32) {
        let area = edge(v[0], v[1], v[2]);
        if area == 0 {
            return;
        }
        if area < 0 {
            v.swap(1, 2);
        }
        let Some((u0, u1, v0, v1)) = self.pixel_bounds(&v) else {
            return;
        };
        let edges = [(v[1], v[2]), (v[2], v[0]), (v[0], v[1])];
        let bias = edges.map(|(a, b)| if is_top_left(a, b) { 0 } else { -1 });
        let step_u = edges.map(|(a, b)| -(b[1] - a[1]) << SUBPIXEL_BITS);
        let step_v = edges.map(|(a, b)| (b[0] - a[0]) << SUBPIXEL_BITS);
        let origin = [u0 << SUBPIXEL_BITS, v0 << SUBPIXEL_BITS];
        let mut row = [0, 1, 2].map(|e| edge(edges[e].0, edges[e].1, origin) + bias[e]);
        let width = self.image.width as usize;
        for py in v0..=v1 {
            let mut w = row;
            for px in u0..=u1 {
                if w[0] >= 0 && w[1] >= 0 && w[2] >= 0 {
                    let z = plane.depth(px as f64, py as f64) as f32;
                    let i = py as usize * width + px as usize;
                    let current = self.image.depth[i];
                    if z > 0.0 && (current == 0.0 || z < current) {
                        self.image.depth[i] = z;
                        self.image.triangle[i] = id;
                    }
                }
                for e in 0..3 {
                    w[e] += step_u[e];
                }
            }
            for e in 0..3 {
                row[e] += step_v[e];
            }
        }
    }

    /// The inclusive pixel index range `(u_min, u_max, v_min, v_max)` whose centres can lie in
    /// the snapped triangle, clamped to the image; `None` when it misses the image.
    fn pixel_bounds(&self, v: &[[i64; 2]; 3]) -> Option<(i64, i64, i64, i64)> {
        let one = 1i64 << SUBPIXEL_BITS;
        let lo = |d: usize| v.iter().map(|p| p[d]).min().unwrap_or(0);
        let hi = |d: usize| v.iter().map(|p| p[d]).max().unwrap_or(-1);
        // Pixel centre u sits at u · 256: the first centre ≥ lo is ceil(lo / 256).
        let ceil = |x: i64| -((-x).div_euclid(one));
        let floor = |x: i64| x.div_euclid(one);
        let u0 = ceil(lo(0)).max(0);
        let u1 = floor(hi(0)).min(i64::from(self.image.width) - 1);
        let v0 = ceil(lo(1)).max(0);
        let v1 = floor(hi(1)).min(i64::from(self.image.height) - 1);
        (u0 <= u1 && v0 <= v1).then_some((u0, u1, v0, v1))
    }
}

/// Edge function of the directed edge `a → b` at `p`: positive on the inside of a triangle
/// with positive area (image coordinates, y down). Exact in i64 for guard-banded inputs.
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// The top-left rule for a positively oriented triangle: a pixel centre exactly on an edge
/// belongs to the triangle only when that edge is a top edge (horizontal, interior below) or
/// a left edge. Of two triangles sharing an edge, exactly one owns it.
fn is_top_left(a: [i64; 2], b: [i64; 2]) -> bool {
    let dx = b[0] - a[0];
    let dy = b[1] - a[1];
    (dy == 0 && dx > 0) || dy < 0
}

/// Snaps an image coordinate to the 1/256-pixel integer grid.
fn snap(p: [f64; 2]) -> [i64; 2] {
    p.map(|c| (c * SUBPIXEL).round() as i64)
}

/// Clips a camera-frame triangle to `z ≥ NEAR_PLANE` (Sutherland–Hodgman on one plane).
fn clip_near(tri: &[[f64; 3]; 3]) -> Polygon<[f64; 3], 4> {
    let mut out = Polygon::new();
    for i in 0..3 {
        let a = tri[i];
        let b = tri[(i + 1) % 3];
        let a_in = a[2] >= NEAR_PLANE;
        let b_in = b[2] >= NEAR_PLANE;
        if a_in {
            out.push(a);
        }
        if a_in != b_in {
            out.push(near_intersection(a, b));
        }
    }
    out
}

/// Where segment `a b` crosses `z = NEAR_PLANE`, computed from the endpoints in a canonical
/// (lexicographic) order so the triangle on either side of a shared edge gets the same bits.
fn near_intersection(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (p, q) = if a.partial_cmp(&b) == Some(std::cmp::Ordering::Greater) {
        (b, a)
    } else {
        (a, b)
    };
    let t = (NEAR_PLANE - p[2]) / (q[2] - p[2]);
    [
        p[0] + t * (q[0] - p[0]),
        p[1] + t * (q[1] - p[1]),
        NEAR_PLANE,
    ]
}

/// Clips a screen-space polygon to the guard band when any corner lies outside it. The new
/// edges all lie far outside the image, so coverage inside the image is unchanged.
fn clip_guard_band(poly: Polygon<[f64; 2], 10>) -> Polygon<[f64; 2], 10> {
    let inside_band = |p: &[f64; 2]| p.iter().all(|c| c.abs() <= GUARD);
    if poly.as_slice().iter().all(inside_band) {
        return poly;
    }
    let mut out = poly;
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
        out = clip_half_plane(&out, axis, sign);
    }
    out
}

/// Keeps the part of `poly` with `sign · p[axis] ≤ GUARD`.
fn clip_half_plane(poly: &Polygon<[f64; 2], 10>, axis: usize, sign: f64) -> Polygon<[f64; 2], 10> {
    let mut out = Polygon::new();
    let pts = poly.as_slice();
    let inside = |p: &[f64; 2]| sign * p[axis] <= GUARD;
    for i in 0..pts.len() {
        let a = pts[i];
        let b = pts[(i + 1) % pts.len()];
        if inside(&a) {
            out.push(a);
        }
        if inside(&a) != inside(&b) {
            let t = (sign * GUARD - a[axis]) / (b[axis] - a[axis]);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    out
}
