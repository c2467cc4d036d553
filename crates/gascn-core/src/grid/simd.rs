//! The hand-vectorised densification kernel.
//!
//! Why hand-written: no crate offers this fused op (normalise, build the rotation of
//! [the equations](super#the-equations), scale, rotate and translate a whole patch), and the
//! model's host-side inference path and the data tools call it once per frame on thousands of
//! coarse points. Written generically per point, the compiler keeps one normal per iteration
//! and the per-point frame (a square root, two divisions, a branch) dominates; laid out as
//! structure-of-arrays over 8 coarse points, the frame is computed once per lane group with
//! blends instead of branches, and each of the `g²` samples costs 6 vector operations.
//!
//! The operation order matches [`super::frame`] and [`super::densify_scalar`] exactly (no
//! fused multiply-add, IEEE `sqrt` and division), so the kernel and its scalar twin agree bit
//! for bit; the tail of fewer than 8 points goes through the scalar frame.

use wide::f32x8;

use super::{frame, FLIP_EPS};
use crate::cloud::Point3;

/// Coarse points per lane group.
const LANES: usize = 8;

/// Writes the `axis.len()²` samples of every point into `out` (`[M·g², 3]`, point-major).
/// Inputs are validated by the caller: equal lengths, finite, normals normalisable, σ ≥ 0,
/// `out.len() == M·g²`.
pub(super) fn densify_kernel(
    centers: &[Point3],
    normals: &[Point3],
    sigma: &[f32],
    axis: &[f32],
    out: &mut [Point3],
) {
    let gg = axis.len() * axis.len();
    debug_assert_eq!(out.len(), centers.len() * gg);
    let groups = centers
        .chunks_exact(LANES)
        .zip(normals.chunks_exact(LANES))
        .zip(sigma.chunks_exact(LANES))
        .zip(out.chunks_exact_mut(LANES * gg));

    for (((pc, nc), sc), out_grp) in groups {
        // Gather AoS → SoA lanes.
        let (mut nx, mut ny, mut nz, mut s) = (
            [0.0f32; LANES],
            [0.0f32; LANES],
            [0.0f32; LANES],
            [0.0f32; LANES],
        );
        let (mut px, mut py, mut pz) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        for l in 0..LANES {
            (nx[l], ny[l], nz[l], s[l]) = (nc[l][0], nc[l][1], nc[l][2], sc[l]);
            (px[l], py[l], pz[l]) = (pc[l][0], pc[l][1], pc[l][2]);
        }
        let (nx, ny, nz, s) = (
            f32x8::from_array(nx),
            f32x8::from_array(ny),
            f32x8::from_array(nz),
            f32x8::from_array(s),
        );
        let (px, py, pz) = (
            f32x8::from_array(px),
            f32x8::from_array(py),
            f32x8::from_array(pz),
        );

        // The frame of THE equations, once per lane group; branches become blends.
        let one = f32x8::splat(1.0);
        let n2 = nx * nx + ny * ny + nz * nz;
        let inv = one / n2.sqrt();
        let (nx, ny, c) = (nx * inv, ny * inv, nz * inv);
        let sxy = nx * nx + ny * ny;
        let upper = c.simd_gt(f32x8::splat(-1.0 + FLIP_EPS)); // t = +1
        let k_up = c
            .simd_ge(f32x8::splat(0.0))
            .select(one / (one + c), (one - c) / sxy);
        let k = upper.select(k_up, one / (one - c));
        let t = upper.select(one, f32x8::splat(-1.0));
        let kx = k * nx;
        let kxy = kx * ny;
        // σ·a and σ·b: the patch's scaled in-plane axes (columns 0 and 1 of R, times σ).
        let (sa0, sa1, sa2) = (s * (one - kx * nx), s * -kxy, s * -(t * nx));
        let (sb0, sb1, sb2) = (s * -(t * kxy), s * (t * (one - (k * ny) * ny)), s * -ny);

        // One output slice of g² samples per lane.
        let mut lane_out = out_grp.chunks_exact_mut(gg);
        let mut dst: [&mut [Point3]; LANES] =
            std::array::from_fn(|_| lane_out.next().unwrap_or_default());

        // q = (p + X·σa) + Y·σb for every sample, scattered back to AoS.
        let mut sample = 0;
        for &x in axis {
            let x = f32x8::splat(x);
            let (rx, ry, rz) = (px + x * sa0, py + x * sa1, pz + x * sa2);
            for &y in axis {
                let y = f32x8::splat(y);
                let qx = (rx + y * sb0).to_array();
                let qy = (ry + y * sb1).to_array();
                let qz = (rz + y * sb2).to_array();
                for (l, d) in dst.iter_mut().enumerate() {
                    d[sample] = [qx[l], qy[l], qz[l]];
                }
                sample += 1;
            }
        }
    }

    // Tail (< 8 points): the scalar frame, same formulas and order.
    let done = centers.len() / LANES * LANES;
    let tail = out[done * gg..].chunks_exact_mut(gg);
    for (((p, n), &s), out_pt) in centers[done..]
        .iter()
        .zip(&normals[done..])
        .zip(&sigma[done..])
        .zip(tail)
    {
        let f = frame(*n);
        let sa = f.a.map(|v| s * v);
        let sb = f.b.map(|v| s * v);
        let mut slots = out_pt.iter_mut();
        for &x in axis {
            for &y in axis {
                if let Some(slot) = slots.next() {
                    *slot = [0, 1, 2].map(|d| (p[d] + x * sa[d]) + y * sb[d]);
                }
            }
        }
    }
}
