//! The kd-tree behind every CPU neighbour query: `kiddo`'s immutable tree over `f32` points.

use super::{check_k, dist_f64, sq_dist, Nearest, Neighbours};
use crate::cloud::{validate, Point3};
use crate::error::Result;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZeroUsize;

type Tree = ImmutableKdTree<f32, 3>;
type Metric = SquaredEuclidean<f32>;

/// Rows handed to one rayon task: large enough to amortise the task and the query scratch,
/// small enough to balance two to sixteen cores on the sizes GASCN uses (1k–16k points).
const ROWS_PER_TASK: usize = 256;

/// A kd-tree over one cloud, built once and queried many times (e.g. the target of ICP).
///
/// Holds a copy of the points so results can be re-scored and ties broken by index.
pub struct KdIndex {
    tree: Tree,
    points: Vec<Point3>,
}

impl std::fmt::Debug for KdIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdIndex")
            .field("points", &self.points.len())
            .finish()
    }
}

impl KdIndex {
    /// Builds the tree over `points` (copied).
    ///
    /// # Errors
    /// [`crate::Error::EmptyCloud`] or [`crate::Error::NonFinite`].
    pub fn build(points: &[Point3]) -> Result<Self> {
        validate(points, "points")?;
        Ok(Self::build_unchecked(points))
    }

    /// Builds without validation; callers have validated `points` (non-empty, finite).
    pub(crate) fn build_unchecked(points: &[Point3]) -> Self {
        // kiddo only fails on an empty slice or more than u32::MAX points; both are excluded
        // by validation and by the u32 indices of the whole crate.
        let tree = Tree::new_from_slice(points).expect("validated non-empty point slice");
        KdIndex {
            tree,
            points: points.to_vec(),
        }
    }

    /// Number of indexed points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the index is empty (never true for a built index).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The indexed points.
    #[must_use]
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// For each query point, the nearest indexed point and its `f64` Euclidean distance.
    ///
    /// When several indexed points are at exactly the same distance, the smallest index wins.
    ///
    /// # Errors
    /// An empty or non-finite `query`.
    pub fn nearest(&self, query: &[Point3]) -> Result<Nearest> {
        validate(query, "query")?;
        Ok(self.nearest_unchecked(query))
    }

    pub(crate) fn nearest_unchecked(&self, query: &[Point3]) -> Nearest {
        let mut out = Nearest {
            indices: vec![0; query.len()],
            distances: vec![0.0; query.len()],
        };
        out.indices
            .par_chunks_mut(ROWS_PER_TASK * 4)
            .zip(out.distances.par_chunks_mut(ROWS_PER_TASK * 4))
            .zip(query.par_chunks(ROWS_PER_TASK * 4))
            .for_each(|((idx, dist), qs)| {
                let mut scratch = Vec::with_capacity(3);
                for ((i, d), q) in idx.iter_mut().zip(dist.iter_mut()).zip(qs) {
                    // The canonical answer (smallest index among exact ties), like every path.
                    self.canonical_top(q, 1, &mut scratch);
                    *i = scratch[0].1;
                    *d = dist_f64(q, &self.points[*i as usize]);
                }
            });
        out
    }

    /// For each query point, its `k` nearest indexed points, nearest first, ties by index.
    ///
    /// # Errors
    /// An empty or non-finite `query`; `k = 0` or `k > self.len()`.
    pub fn knn(&self, query: &[Point3], k: usize) -> Result<Neighbours> {
        validate(query, "query")?;
        check_k(k, self.len(), true, "the indexed cloud")?;
        Ok(self.knn_unchecked(query, k))
    }

    pub(crate) fn knn_unchecked(&self, query: &[Point3], k: usize) -> Neighbours {
        self.fill_rows(query.len(), k, |row, scratch, idx, d2| {
            self.canonical_top(&query[row], k, scratch);
            for (c, &(d, j)) in scratch.iter().take(k).enumerate() {
                idx[c] = j;
                d2[c] = d;
            }
        })
    }

    /// The kNN graph of the indexed cloud over itself (see [`super::knn`]).
    pub(crate) fn self_knn(&self, k: usize, include_self: bool) -> Neighbours {
        // One extra candidate when the point itself must be dropped from the list.
        let want = if include_self { k } else { k + 1 };
        self.fill_rows(self.len(), k, |row, scratch, idx, d2| {
            self.canonical_top(&self.points[row], want, scratch);
            finish_self_row(row as u32, scratch, include_self, idx, d2);
        })
    }

    /// Runs `row_fn(row, scratch, idx_row, d2_row)` for every row, in parallel chunks.
    fn fill_rows(
        &self,
        rows: usize,
        k: usize,
        row_fn: impl Fn(usize, &mut Vec<(f32, u32)>, &mut [u32], &mut [f32]) + Sync,
    ) -> Neighbours {
        let mut idx = vec![0u32; rows * k];
        let mut d2 = vec![0f32; rows * k];
        idx.par_chunks_mut(ROWS_PER_TASK * k)
            .zip(d2.par_chunks_mut(ROWS_PER_TASK * k))
            .enumerate()
            .for_each(|(chunk, (idx, d2))| {
                let mut scratch = Vec::with_capacity(k + 2);
                for (r, (ir, dr)) in idx.chunks_mut(k).zip(d2.chunks_mut(k)).enumerate() {
                    row_fn(chunk * ROWS_PER_TASK + r, &mut scratch, ir, dr);
                }
            });
        Neighbours::from_parts(k, idx, d2)
    }

    /// Fills `out` with the `m` nearest indexed points to `q` as `(sq_dist, index)`, sorted by
    /// distance then index — the canonical answer, whatever order the tree visits ties in.
    pub(crate) fn canonical_top(&self, q: &Point3, m: usize, out: &mut Vec<(f32, u32)>) {
        out.clear();
        let n = self.len();
        let by_dist_then_index =
            |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if m >= n {
            out.extend(
                self.points
                    .iter()
                    .enumerate()
                    .map(|(j, p)| (sq_dist(q, p), j as u32)),
            );
            out.sort_unstable_by(by_dist_then_index);
            return;
        }
        // Candidates are re-scored with sq_dist, the formula of every other path and of the
        // brute-force reference, so ties and order never depend on kiddo's rounding.
        let scored = |item: u32| (sq_dist(q, &self.points[item as usize]), item);
        // m + 1 candidates tell whether the m-th distance is tied with an excluded point.
        let take = NonZeroUsize::new(m + 1).expect("m + 1 > 0");
        let res = self.tree.query(q).nearest_n::<Metric>(take).execute();
        out.extend(res.iter().map(|r| scored(r.item)));
        out.sort_unstable_by(by_dist_then_index);
        if out.len() > m && out[m].0 <= widened(out[m - 1].0) {
            // A tie (or a near tie, within rounding) straddles the cut: gather every point a
            // little beyond the m-th distance and keep the m smallest by (distance, index).
            // The radius is widened because kiddo's pruning can round points lying exactly at
            // it out of the result (seen on a real completion: 8 tied copies of a scan point,
            // `within(d)` found none of them).
            let radius = widened(out[m - 1].0);
            out.clear();
            let all = self.tree.query(q).within::<Metric>(radius).execute();
            out.extend(all.iter().map(|r| scored(r.item)));
            out.sort_unstable_by(by_dist_then_index);
        }
        if out.len() < m {
            // Never observed after the widening; an exhaustive answer beats a wrong or missing
            // one.
            out.clear();
            out.extend((0..n as u32).map(scored));
            out.sort_unstable_by(by_dist_then_index);
        }
        out.truncate(m);
    }
}

/// A squared distance widened by 16 ulps (and off zero): the radius within which a search
/// must look to find every point whose distance rounds to `d2` in some evaluation order.
fn widened(d2: f32) -> f32 {
    d2 * (1.0 + 16.0 * f32::EPSILON) + f32::MIN_POSITIVE
}

/// Writes one row of a self-kNN graph from the canonical candidate list of point `me` (its
/// `k` nearest points when `include_self`, else its `k + 1` nearest, sorted by distance then
/// index): the point itself first when `include_self`, then the nearest other points.
pub(crate) fn finish_self_row(
    me: u32,
    list: &[(f32, u32)],
    include_self: bool,
    idx: &mut [u32],
    d2: &mut [f32],
) {
    let k = idx.len();
    let mut c = 0;
    if include_self {
        idx[0] = me;
        d2[0] = 0.0;
        c = 1;
    }
    for &(d, j) in list {
        if c == k {
            break;
        }
        if j != me {
            idx[c] = j;
            d2[c] = d;
            c += 1;
        }
    }
    debug_assert_eq!(c, k);
}
