//! Area-weighted uniform sampling of a mesh surface.
//!
//! A triangle is chosen with probability proportional to its area (binary search of a uniform
//! number in the cumulative areas, in f64 so that a large mesh's tiny triangles keep their
//! share), and a point in it by the square-root barycentric map
//! `p = (1 - √r₁) a + √r₁ (1 - r₂) b + √r₁ r₂ c`, which is uniform over the triangle.
//!
//! Determinism: samples are drawn in fixed-size chunks, chunk `k` from a `ChaCha8Rng` seeded
//! with `seed` on stream `k`. The chunks run in parallel, but which numbers a chunk uses does not
//! depend on the thread that runs it, so the output is the same for every thread count and on
//! every platform (ChaCha is specified bit-for-bit; `rand` documents its f64 conversion).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::TriMesh;
use crate::cloud::{Point3, PointCloud};
use crate::error::{Error, Result};

/// The number of points PCN's ground-truth clouds have (16 384), the default sample count.
pub const DEFAULT_SAMPLES: usize = 16_384;

/// Samples per chunk: each chunk has its own random stream. Part of the output's definition:
/// changing it changes which points a seed gives.
const CHUNK: usize = 4096;

/// Samples `n` points uniformly by area on the surface of `mesh`, each with the unit normal of
/// the triangle it lies on (right-hand rule on the winding).
///
/// Returns a cloud of `n` points, `[n, 3]`, in the mesh's units, with `normals` set (`[n, 3]`)
/// and no colours. The same `mesh`, `n` and `seed` give the same cloud on every run, thread
/// count and platform; different seeds give independent samples.
///
/// # Errors
/// [`Error::InvalidArgument`] when `n` is 0, when the mesh breaks [`TriMesh`]'s invariant, or
/// when its total area is zero (no triangles, or only degenerate ones) or not finite.
///
/// ```
/// use gascn_core::mesh::{sample_surface, TriMesh};
///
/// let tri = TriMesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]])?;
/// let cloud = sample_surface(&tri, 100, 7)?;
/// assert!(cloud.points.iter().all(|p| p[0] + p[1] <= 1.0 + 1e-6 && p[2] == 0.0));
/// assert_eq!(cloud, sample_surface(&tri, 100, 7)?);
/// # Ok::<(), gascn_core::Error>(())
/// ```
pub fn sample_surface(mesh: &TriMesh, n: usize, seed: u64) -> Result<PointCloud> {
    if n == 0 {
        return Err(Error::invalid(
            "n",
            "the number of samples must be at least 1",
        ));
    }
    mesh.validate()?;
    let cumulative = cumulative_areas(mesh);
    let total = cumulative.last().copied().unwrap_or(0.0);
    if !(total > 0.0 && total.is_finite()) {
        return Err(Error::invalid(
            "mesh",
            format!(
                "cannot sample a surface of area {total} ({} triangles)",
                mesh.len()
            ),
        ));
    }
    let normals: Vec<Point3> = (0..mesh.len()).map(|i| mesh.face_normal(i)).collect();
    let mut points = vec![[0f32; 3]; n];
    let mut point_normals = vec![[0f32; 3]; n];
    points
        .par_chunks_mut(CHUNK)
        .zip(point_normals.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(k, (pts, nrm))| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(k as u64);
            for (p, nr) in pts.iter_mut().zip(nrm.iter_mut()) {
                let face = pick_face(&cumulative, rng.random::<f64>() * total);
                *p = point_in_triangle(mesh.corners(face), rng.random(), rng.random());
                *nr = normals[face];
            }
        });
    PointCloud::new(points, Some(point_normals), None)
}

/// Running sums of the triangle areas: entry `i` is the area of triangles `0..=i`.
fn cumulative_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut sum = 0.0;
    (0..mesh.len())
        .map(|i| {
            sum += mesh.face_area(i);
            sum
        })
        .collect()
}

/// The triangle whose cumulative-area interval holds `target` (in `[0, total)`): the first
/// with a running sum above it. A zero-area triangle has an empty interval and is never chosen.
fn pick_face(cumulative: &[f64], target: f64) -> usize {
    let i = cumulative.partition_point(|&c| c <= target);
    // Rounding can put `target` at the very end; the last triangle with area takes it then.
    if i < cumulative.len() {
        i
    } else {
        let last = cumulative.last().copied().unwrap_or(0.0);
        cumulative.partition_point(|&c| c < last)
    }
}

/// The point with barycentric coordinates from the square-root map of `(r1, r2)` in `[0, 1)²`.
fn point_in_triangle([a, b, c]: [Point3; 3], r1: f64, r2: f64) -> Point3 {
    let s = r1.sqrt();
    let (wa, wb, wc) = (1.0 - s, s * (1.0 - r2), s * r2);
    [0, 1, 2].map(|d| (wa * f64::from(a[d]) + wb * f64::from(b[d]) + wc * f64::from(c[d])) as f32)
}
