//! Brute-force O(N·M) twins of the kd-tree queries: the oracle the tests compare against.
//!
//! Same contract, same tie-breaking (distance, then index), same `f32` distance formula; no
//! input validation beyond what the fast path's public functions do. Slow: use only for
//! checking.

use super::{dist_f64, sq_dist, KnnOptions, Nearest, Neighbours};
use crate::cloud::Point3;

fn top_k(q: &Point3, target: &[Point3], k: usize, skip: Option<usize>) -> Vec<(f32, u32)> {
    let mut all: Vec<(f32, u32)> = target
        .iter()
        .enumerate()
        .filter(|(j, _)| Some(*j) != skip)
        .map(|(j, p)| (sq_dist(q, p), j as u32))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.truncate(k);
    all
}

/// Reference for [`super::knn`]; `k` must be valid for `points`.
#[must_use]
pub fn knn(points: &[Point3], k: usize, opts: &KnnOptions) -> Neighbours {
    let mut idx = Vec::with_capacity(points.len() * k);
    let mut d2 = Vec::with_capacity(points.len() * k);
    for (i, q) in points.iter().enumerate() {
        if opts.include_self {
            idx.push(i as u32);
            d2.push(0.0);
            for (d, j) in top_k(q, points, k - 1, Some(i)) {
                idx.push(j);
                d2.push(d);
            }
        } else {
            for (d, j) in top_k(q, points, k, Some(i)) {
                idx.push(j);
                d2.push(d);
            }
        }
    }
    Neighbours::from_parts(k, idx, d2)
}

/// Reference for [`super::knn_cross`].
#[must_use]
pub fn knn_cross(query: &[Point3], target: &[Point3], k: usize) -> Neighbours {
    let mut idx = Vec::with_capacity(query.len() * k);
    let mut d2 = Vec::with_capacity(query.len() * k);
    for q in query {
        for (d, j) in top_k(q, target, k, None) {
            idx.push(j);
            d2.push(d);
        }
    }
    Neighbours::from_parts(k, idx, d2)
}

/// Reference for [`super::nearest`].
#[must_use]
pub fn nearest(query: &[Point3], target: &[Point3]) -> Nearest {
    let mut out = Nearest::default();
    for q in query {
        let (_, j) = top_k(q, target, 1, None)[0];
        out.indices.push(j);
        out.distances.push(dist_f64(q, &target[j as usize]));
    }
    out
}
