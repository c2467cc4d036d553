//! The fast path of the self-kNN graph: a uniform cell grid with block-wise SIMD distances.
//!
//! Why not only the kd-tree: a graph over the cloud itself queries every point, and points of
//! one grid cell share their candidate set (the 3×3×3 block of cells around it). Gathering that
//! block once into structure-of-arrays buffers and scoring all its queries with 8-wide SIMD is
//! several times faster than one kd-tree descent and priority queue per point (kiddo's
//! `nearest_n` at k = 20). No crate offers this fused self-join, so it is written here.
//!
//! Exactness does not depend on the cell size: a query's answer is accepted only when its
//! k-th distance is strictly inside the block (closer than the block's nearest face), so no
//! point outside the block can be among or tied with its k nearest. Otherwise the block grows
//! by rings of cells (up to [`MAX_RING`]) and, failing that, the kd-tree ([`super::KdIndex`])
//! answers; the cell size only decides how often.

use super::kdtree::{finish_self_row, KdIndex};
use super::{dist_f64, Nearest, Neighbours};
use crate::cloud::{bounds, Point3};
use rayon::prelude::*;
use std::sync::{Mutex, OnceLock};
use wide::f32x8;

/// Target mean number of points per non-empty cell for a kNN graph, per neighbour wanted: on a
/// surface the 3×3×3 block then holds ~4–5 k candidates and ~99% of queries are decided by it.
const OCCUPANCY_PER_NEIGHBOUR: f64 = 0.4;
/// Target occupancy for nearest-point queries (k = 1): a little coarser than 0.4 so queries a
/// bit off the target surface (predictions) still find their nearest point inside the block.
const OCCUPANCY_NEAREST: f64 = 2.0;
/// Nearest-point queries are grouped by super-cells of `SUPER`³ cells, and each group scores the
/// block of cells one ring around its super-cell: one gather serves ~`SUPER`³× more queries.
const SUPER: usize = 2;
/// Widest block (in rings of cells around the query's cell) tried before the kd-tree fallback.
const MAX_RING: usize = 3;
/// Never allocate more than this many cells per point (collinear data, far outliers).
const MAX_CELLS_PER_POINT: f64 = 8.0;

struct Grid {
    origin: Point3,
    h: f32,
    dims: [usize; 3],
    /// `start[c]..start[c + 1]`: the sorted positions of cell `c`'s points.
    start: Vec<u32>,
    /// Point coordinates and original indices, sorted by cell (x fastest).
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    ids: Vec<u32>,
}

impl Grid {
    fn cell_of(&self, p: &Point3) -> [usize; 3] {
        let c = |d: usize| {
            let v = ((p[d] - self.origin[d]) / self.h) as usize; // saturates at 0 for negatives
            v.min(self.dims[d] - 1)
        };
        [c(0), c(1), c(2)]
    }

    fn linear(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    fn build(points: &[Point3], h: f32, lo: Point3, hi: Point3) -> Grid {
        let dims = [0, 1, 2].map(|d| (((hi[d] - lo[d]) / h) as usize + 1).max(1));
        let mut g = Grid {
            origin: lo,
            h,
            dims,
            start: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            zs: Vec::new(),
            ids: Vec::new(),
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let cell: Vec<u32> = points
            .iter()
            .map(|p| g.linear(g.cell_of(p)) as u32)
            .collect();
        let mut start = vec![0u32; ncell + 1];
        for &c in &cell {
            start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let n = points.len();
        let (mut xs, mut ys, mut zs, mut ids) =
            (vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0u32; n]);
        let mut fill = start.clone();
        for (i, (&c, p)) in cell.iter().zip(points).enumerate() {
            let at = fill[c as usize] as usize;
            fill[c as usize] += 1;
            (xs[at], ys[at], zs[at], ids[at]) = (p[0], p[1], p[2], i as u32);
        }
        (g.start, g.xs, g.ys, g.zs, g.ids) = (start, xs, ys, zs, ids);
        g
    }

    /// How far `q` lies outside the grid's box (0 inside), in the largest axis's gap.
    fn outside(&self, q: &Point3) -> f32 {
        (0..3)
            .map(|d| {
                let hi = self.origin[d] + self.dims[d] as f32 * self.h;
                (self.origin[d] - q[d]).max(q[d] - hi)
            })
            .fold(0f32, f32::max)
    }

    fn occupied(&self) -> usize {
        self.start.windows(2).filter(|w| w[1] > w[0]).count()
    }
}

/// Picks the cell size: a first guess from the bounding box, corrected once from the measured
/// occupancy (surfaces and volumes scale differently, one correction lands close for both).
fn choose_grid(points: &[Point3], target: f64) -> Option<Grid> {
    let (lo, hi) = bounds(points)?;
    let n = points.len() as f64;
    let ext = [0, 1, 2].map(|d| f64::from(hi[d] - lo[d]));
    let max_ext = ext.iter().copied().fold(0.0, f64::max);
    if max_ext <= 0.0 || !max_ext.is_finite() {
        return None; // all points equal: the kd-tree handles it
    }
    // Floor from the cell budget: cells ≈ Π(ext/h + 1) ≤ MAX_CELLS_PER_POINT · n.
    let min_h = |budget: f64| {
        let mut h = max_ext / budget.cbrt();
        while ext.iter().map(|e| e / h + 1.0).product::<f64>() > budget {
            h *= 1.25;
        }
        h
    };
    let h_floor = min_h(MAX_CELLS_PER_POINT * n);
    // Surface guess: area of the bounding box's largest faces spread over n / target cells.
    let mut e = ext;
    e.sort_by(f64::total_cmp);
    let area = (e[2] * e[1]).max(e[2] * e[2] * 1e-6);
    let mut h = (area * target / n).sqrt().max(h_floor);
    let mut grid = Grid::build(points, h as f32, lo, hi);
    let mut occ = n / grid.occupied() as f64;
    // Occupancy grows like h^dim with dim = 2 on a surface, 3 in a volume: correct assuming a
    // surface, then with the dimension the last two measurements imply (the first estimate is
    // poor when a cell holds about one point, hence up to three corrections; each costs one
    // counting sort).
    let mut dim = 2.0;
    for _ in 0..3 {
        if (occ / target - 1.0).abs() <= 0.3 {
            break;
        }
        let h_next = (h * (target / occ).powf(1.0 / dim)).max(h_floor);
        if h_next == h {
            break;
        }
        let next = Grid::build(points, h_next as f32, lo, hi);
        let occ_next = n / next.occupied() as f64;
        dim = ((occ_next / occ).ln() / (h_next / h).ln()).clamp(1.0, 3.0);
        if !dim.is_finite() {
            dim = 2.0;
        }
        (grid, h, occ) = (next, h_next, occ_next);
    }
    Some(grid)
}

/// Row-pointer wrapper: each row of the output is written by exactly one task (every point
/// lives in exactly one cell), so the unsynchronised writes never alias.
#[derive(Clone, Copy)]
struct Rows {
    idx: *mut u32,
    d2: *mut f32,
}
unsafe impl Send for Rows {}
unsafe impl Sync for Rows {}

impl Rows {
    /// # Safety
    /// `row < n` and no other live reference to row `row` exists.
    #[allow(clippy::mut_from_ref)]
    unsafe fn row(&self, row: usize, k: usize) -> (&mut [u32], &mut [f32]) {
        // SAFETY: guaranteed by the caller; the buffers hold n * k elements.
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.idx.add(row * k), k),
                std::slice::from_raw_parts_mut(self.d2.add(row * k), k),
            )
        }
    }
}

/// The self-kNN graph of `points` (validated, `k` checked) through the cell grid, with
/// kd-tree fallback per query. Same contract and bit-identical results as
/// [`KdIndex::self_knn`].
pub(crate) fn self_knn(points: &[Point3], k: usize, include_self: bool) -> Neighbours {
    let want = if include_self { k } else { k + 1 };
    let n = points.len();
    let grid = match choose_grid(points, OCCUPANCY_PER_NEIGHBOUR * want as f64) {
        Some(g) if want < n => g,
        _ => return KdIndex::build_unchecked(points).self_knn(k, include_self),
    };
    let tree: OnceLock<KdIndex> = OnceLock::new();
    let mut idx = vec![0u32; n * k];
    let mut d2 = vec![0f32; n * k];
    let rows = Rows {
        idx: idx.as_mut_ptr(),
        d2: d2.as_mut_ptr(),
    };
    let cells: Vec<u32> = (0..grid.start.len() - 1)
        .filter(|&c| grid.start[c + 1] > grid.start[c])
        .map(|c| c as u32)
        .collect();
    let [nx, ny, _] = grid.dims;
    let work = |chunk: &[u32]| {
        let mut cand = Candidates::default();
        let mut wider = Candidates::default();
        let mut keys: Vec<u64> = Vec::new();
        let mut list: Vec<(f32, u32)> = Vec::with_capacity(want + 1);
        for &c in chunk {
            let c = c as usize;
            let cc = [c % nx, (c / nx) % ny, c / (nx * ny)];
            let block = Block::around(&grid, cc, 1, 1);
            cand.gather(&grid, &block);
            for pos in grid.start[c] as usize..grid.start[c + 1] as usize {
                let q = [grid.xs[pos], grid.ys[pos], grid.zs[pos]];
                let row = grid.ids[pos] as usize;
                let margin = face_distance(&grid, &q, &block);
                // Only candidates strictly inside the block's inscribed ball can be part of an
                // accepted answer; fewer than `want` of them means the block does not decide.
                cand.score_within(&q, margin * margin, &mut keys);
                list.clear();
                let mut ring = 1;
                while keys.len() < want && ring < MAX_RING {
                    // Undecided: widen the block by a ring of cells (rare; ~1% of queries on
                    // surfaces) before paying for a kd-tree over the whole cloud.
                    ring += 1;
                    let wide = Block::ring(&grid, cc, ring);
                    wider.gather(&grid, &wide);
                    let m = face_distance(&grid, &q, &wide);
                    wider.score_within(&q, m * m, &mut keys);
                }
                if keys.len() >= want {
                    keys.select_nth_unstable(want - 1);
                    keys[..want].sort_unstable();
                    list.extend(keys[..want].iter().map(|&key| unpack(key)));
                } else {
                    tree.get_or_init(|| KdIndex::build_unchecked(points))
                        .canonical_top(&q, want, &mut list);
                }
                // SAFETY: `row` < n and each row index occurs once in `grid.ids`.
                let (ir, dr) = unsafe { rows.row(row, k) };
                finish_self_row(row as u32, &list, include_self, ir, dr);
            }
        }
    };
    run_chunks(&cells, n, 256, work);
    Neighbours::from_parts(k, idx, d2)
}

/// For each query point its nearest target point (ties: the smallest index) through a grid on
/// `target`, queries grouped by super-cell. A query the block does not decide (a prediction
/// off the target surface) is retried in its group's block widened by rings of cells; those
/// still undecided after [`MAX_RING`] rings, and those far outside the target's grid (an
/// untrained prediction, outliers), are answered by scanning every target point when few, else
/// by the tile search ([`Tiles`]). Inputs are validated.
pub(crate) fn nearest(query: &[Point3], target: &[Point3]) -> Nearest {
    let grid = match choose_grid(target, OCCUPANCY_NEAREST) {
        Some(g) if target.len() > 1 => g,
        _ => return KdIndex::build_unchecked(target).nearest_unchecked(query),
    };
    let n = query.len();
    // Bin the queries into super-cells of the target grid (clamped at its border, see
    // face_distance).
    let sdims = grid.dims.map(|d| d.div_ceil(SUPER));
    let super_of = |q: &Point3| {
        let c = grid.cell_of(q);
        c[0] / SUPER + sdims[0] * (c[1] / SUPER + sdims[1] * (c[2] / SUPER))
    };
    let qcell: Vec<u32> = query.iter().map(|q| super_of(q) as u32).collect();
    let ncell = sdims[0] * sdims[1] * sdims[2];
    let mut qstart = vec![0u32; ncell + 1];
    for &c in &qcell {
        qstart[c as usize + 1] += 1;
    }
    for c in 0..ncell {
        qstart[c + 1] += qstart[c];
    }
    let mut order = vec![0u32; n];
    let mut fill = qstart.clone();
    for (i, &c) in qcell.iter().enumerate() {
        order[fill[c as usize] as usize] = i as u32;
        fill[c as usize] += 1;
    }
    let cells: Vec<u32> = (0..ncell)
        .filter(|&c| qstart[c + 1] > qstart[c])
        .map(|c| c as u32)
        .collect();
    let mut out = Nearest {
        indices: vec![0; n],
        distances: vec![0.0; n],
    };
    let slots = Slots {
        idx: out.indices.as_mut_ptr(),
        dist: out.distances.as_mut_ptr(),
    };
    let undecided: Mutex<Vec<u32>> = Mutex::new(Vec::new());
    let [sx, sy, _] = sdims;
    let work = |chunk: &[u32]| {
        let mut cand = Candidates::default();
        let mut wider = Candidates::default();
        let mut left: Vec<u32> = Vec::new();
        for &c in chunk {
            let c = c as usize;
            let first = [c % sx, (c / sx) % sy, c / (sx * sy)].map(|v| v * SUPER);
            let block = Block::around(&grid, first, SUPER, 1);
            cand.gather(&grid, &block);
            // The widest block gathered so far for this group (gathered on its first miss:
            // misses cluster, where the prediction strays from the target surface together).
            let mut wide: Option<(usize, Block)> = None;
            for &i in &order[qstart[c] as usize..qstart[c + 1] as usize] {
                let q = &query[i as usize];
                let margin = face_distance(&grid, q, &block);
                let mut hit = cand.nearest_within(q, margin * margin);
                if hit.is_none() && grid.outside(q) > FAR_CELLS * grid.h {
                    // Far outside the target: wider blocks would rarely decide it (routing
                    // only; every path is exact).
                    left.push(i);
                    continue;
                }
                while hit.is_none() {
                    let ring = match &wide {
                        Some((r, b)) => {
                            let m = face_distance(&grid, q, b);
                            hit = wider.nearest_within(q, m * m);
                            if hit.is_some() || *r == MAX_RING {
                                break;
                            }
                            r + 1
                        }
                        None => 2,
                    };
                    let b = Block::around(&grid, first, SUPER, ring);
                    wider.gather(&grid, &b);
                    wide = Some((ring, b));
                }
                match hit {
                    // SAFETY: each query index occurs exactly once in `order`.
                    Some((_, j)) => unsafe {
                        slots.set(i as usize, j, dist_f64(q, &target[j as usize]))
                    },
                    None => left.push(i),
                }
            }
        }
        if !left.is_empty() {
            undecided
                .lock()
                .expect("no task panics holding the lock")
                .extend(left);
        }
    };
    run_chunks(&cells, n, 512, work);
    let mut left = undecided.into_inner().expect("no task panicked");
    left.sort_unstable(); // deterministic order (the answers do not depend on it)
    if !left.is_empty() && left.len() <= FEW_UNDECIDED {
        // A few: scanning every target point costs less than building the tiles.
        let mut all = Candidates::default();
        all.gather(&grid, &Block::whole(&grid));
        left.retain(|&i| {
            let q = &query[i as usize];
            // None only when every squared distance overflows f32: the kd-tree decides those.
            let Some((_, j)) = all.nearest_within(q, f32::INFINITY) else {
                return true;
            };
            // SAFETY: `left` holds each undecided query once, and no task runs any more.
            unsafe { slots.set(i as usize, j, dist_f64(q, &target[j as usize])) };
            false
        });
    } else if !left.is_empty() {
        let tiles = Tiles::build(&grid);
        let overflowed: Mutex<Vec<u32>> = Mutex::new(Vec::new());
        let far = |chunk: &[u32]| {
            let mut scratch = TileScratch::default();
            let mut lost = Vec::new();
            for &i in chunk {
                let q = &query[i as usize];
                match tiles.nearest(q, &mut scratch) {
                    // SAFETY: `left` holds each undecided query once, and no other task
                    // writes its slot.
                    Some((_, j)) => unsafe {
                        slots.set(i as usize, j, dist_f64(q, &target[j as usize]));
                    },
                    None => lost.push(i),
                }
            }
            if !lost.is_empty() {
                overflowed
                    .lock()
                    .expect("no task panics holding the lock")
                    .extend(lost);
            }
        };
        if left.len() < FAR_SERIAL_BELOW {
            far(&left);
        } else {
            left.par_chunks(FAR_PER_TASK).for_each(far);
        }
        left = overflowed.into_inner().expect("no task panicked");
        left.sort_unstable();
    }
    if !left.is_empty() {
        // Every squared distance overflows f32 (coordinates beyond ~1e19): the kd-tree, which
        // compares in its own way, decides those.
        let queries: Vec<Point3> = left.iter().map(|&i| query[i as usize]).collect();
        let found = KdIndex::build_unchecked(target).nearest_unchecked(&queries);
        for (k, &i) in left.iter().enumerate() {
            // SAFETY: as above.
            unsafe { slots.set(i as usize, found.indices[k], found.distances[k]) };
        }
    }
    out
}

/// At most this many undecided queries are answered by scanning every target point, one SIMD
/// pass each, instead of by the tiles: on 16,384 target points the scan costs ~6 µs a query
/// after a ~40 µs gather, building the tiles ~280 µs and then ~1 µs a query (measured once on
/// the development machine), so they break even near 40.
const FEW_UNDECIDED: usize = 48;
/// A query farther than this many cells outside the target's grid goes straight to the tile
/// search: its nearest distance is at least that far, more than the few cells a block of
/// [`MAX_RING`] rings around its clamped cell usually reaches inward, so widening would mostly
/// cost gathers. A choice of route only: every route gives the same, exact answer.
const FAR_CELLS: f32 = MAX_RING as f32;
/// Far queries per rayon task, and below how many they run on the calling thread.
const FAR_PER_TASK: usize = 256;
const FAR_SERIAL_BELOW: usize = 512;

/// The target's points grouped by tiles of `side`³ grid cells, each tile with the bounding box
/// of its own points: the coarse level that answers queries the cell blocks do not decide
/// (far from the target, or in a gap wider than the blocks).
///
/// Why not the kd-tree: far from a surface many points lie at nearly the same distance, and a
/// kd-tree descent then visits a large part of the tree (a prediction at initialisation, up to
/// a few diagonals from the target, cost 15× a query on the surface). A tile's box bounds the
/// distance of all its points from below, so a query scores every box (one SIMD pass over a
/// few hundred), scans the tile with the smallest bound, and then only the tiles whose bound
/// is not beyond the best distance found: for a far query, the one or few tiles facing it.
struct Tiles {
    /// `start[t]..start[t + 1]`: tile `t`'s lanes in `x8`, `y8`, `z8` (and `8 ×` that in
    /// `ids`); each tile padded to whole lanes with points at +∞ (index `u32::MAX`), so a tile
    /// is scanned in place.
    start: Vec<u32>,
    x8: Vec<f32x8>,
    y8: Vec<f32x8>,
    z8: Vec<f32x8>,
    ids: Vec<u32>,
    /// The tiles' boxes (lower and upper corners per axis) in 8-lane vectors; the lanes past
    /// the last tile are boxes at +∞, whose bound is +∞.
    lo: [Vec<f32x8>; 3],
    hi: [Vec<f32x8>; 3],
}

/// Per-task buffer of [`Tiles::nearest`].
#[derive(Default)]
struct TileScratch {
    bounds: Vec<f32>,
    picked: Vec<(f32, u32)>,
}

impl Tiles {
    /// Tiles over `grid`: about [`TILE_POINTS`] points per tile on a surface (more in a
    /// volume; the answers do not depend on it).
    fn build(grid: &Grid) -> Tiles {
        let side = (TILE_POINTS / OCCUPANCY_NEAREST)
            .sqrt()
            .round()
            .clamp(1.0, 16.0) as usize;
        let tdims = grid.dims.map(|d| d.div_ceil(side));
        let [nx, ny, _] = grid.dims;
        let ncell = grid.start.len() - 1;
        let tile_of = |c: usize| {
            let cc = [c % nx, (c / nx) % ny, c / (nx * ny)].map(|v| v / side);
            cc[0] + tdims[0] * (cc[1] + tdims[1] * cc[2])
        };
        // Each tile's cells, in grid order (a counting sort of the occupied cells by tile).
        let ntile = tdims[0] * tdims[1] * tdims[2];
        let mut first = vec![0u32; ntile + 1];
        for c in 0..ncell {
            if grid.start[c + 1] > grid.start[c] {
                first[tile_of(c) + 1] += 1;
            }
        }
        for t in 0..ntile {
            first[t + 1] += first[t];
        }
        let mut cells = vec![0u32; first[ntile] as usize];
        let mut fill = first.clone();
        for c in 0..ncell {
            if grid.start[c + 1] > grid.start[c] {
                let t = tile_of(c);
                cells[fill[t] as usize] = c as u32;
                fill[t] += 1;
            }
        }
        let mut tiles = Tiles {
            start: vec![0],
            x8: Vec::new(),
            y8: Vec::new(),
            z8: Vec::new(),
            ids: Vec::new(),
            lo: Default::default(),
            hi: Default::default(),
        };
        let mut boxes: [[Vec<f32>; 3]; 2] = Default::default();
        let mut buf: [Vec<f32>; 3] = Default::default();
        let mut idbuf: Vec<u32> = Vec::new();
        for t in 0..ntile {
            let own = &cells[first[t] as usize..first[t + 1] as usize];
            if own.is_empty() {
                continue;
            }
            buf.iter_mut().for_each(Vec::clear);
            idbuf.clear();
            for &c in own {
                let (a, b) = (
                    grid.start[c as usize] as usize,
                    grid.start[c as usize + 1] as usize,
                );
                buf[0].extend_from_slice(&grid.xs[a..b]);
                buf[1].extend_from_slice(&grid.ys[a..b]);
                buf[2].extend_from_slice(&grid.zs[a..b]);
                idbuf.extend_from_slice(&grid.ids[a..b]);
            }
            for d in 0..3 {
                boxes[0][d].push(buf[d].iter().copied().fold(f32::INFINITY, f32::min));
                boxes[1][d].push(buf[d].iter().copied().fold(f32::NEG_INFINITY, f32::max));
            }
            let padded = idbuf.len().div_ceil(8) * 8;
            idbuf.resize(padded, u32::MAX);
            tiles.ids.extend_from_slice(&idbuf);
            for (d, out) in [&mut tiles.x8, &mut tiles.y8, &mut tiles.z8]
                .into_iter()
                .enumerate()
            {
                buf[d].resize(padded, f32::INFINITY);
                out.extend(buf[d].chunks_exact(8).map(lanes8));
            }
            tiles.start.push(tiles.x8.len() as u32);
        }
        let count = tiles.len();
        let to_lanes = |mut v: Vec<f32>| {
            v.resize(count.div_ceil(8) * 8, f32::INFINITY);
            v.chunks_exact(8).map(lanes8).collect::<Vec<_>>()
        };
        let [lo, hi] = boxes;
        tiles.lo = lo.map(to_lanes);
        tiles.hi = hi.map(to_lanes);
        tiles
    }

    /// The nearest point `(d², index)` of `q` (smallest index among ties), or None when every
    /// squared distance overflows f32.
    ///
    /// The bound of a tile is computed with the operations of the candidates' d² (per-axis
    /// gap, squares summed x, y, z, no FMA) on the gap to its box, and rounding is monotone:
    /// no point of a tile can score below its bound, so a tile whose bound exceeds the best d²
    /// found holds neither a nearer point nor one that ties.
    fn nearest(&self, q: &Point3, s: &mut TileScratch) -> Option<(f32, u32)> {
        let qv = q.map(f32x8::splat);
        let zero = f32x8::splat(0.0);
        s.bounds.clear();
        for c in 0..self.lo[0].len() {
            let gap = |d: usize| (self.lo[d][c] - qv[d]).max(qv[d] - self.hi[d][c]).max(zero);
            let (gx, gy, gz) = (gap(0), gap(1), gap(2));
            s.bounds
                .extend_from_slice((gx * gx + gy * gy + gz * gz).as_array());
        }
        s.bounds.truncate(self.len());
        let first = (0..self.len()).min_by(|&a, &b| s.bounds[a].total_cmp(&s.bounds[b]))?;
        let mut best = self.scan(first, q, f32::MAX)?;
        // The other tiles that may hold a nearer or tying point, nearest bound first, so the
        // best distance shrinks early and the later ones are skipped.
        s.picked.clear();
        s.picked.extend(
            (0..self.len())
                .filter(|&t| t != first && s.bounds[t] <= best.0)
                .map(|t| (s.bounds[t], t as u32)),
        );
        s.picked.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        for &(bound, t) in &s.picked {
            if bound > best.0 {
                break;
            }
            // (d², index) order: the nearer, then the smaller index.
            if let Some(other) = self.scan(t as usize, q, best.0) {
                if other < best {
                    best = other;
                }
            }
        }
        Some(best)
    }

    /// Number of tiles (the non-empty ones).
    fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// The nearest point of tile `t` to `q`, `(d², index)`, if its d² is at most `upto`.
    fn scan(&self, t: usize, q: &Point3, upto: f32) -> Option<(f32, u32)> {
        let (a, b) = (self.start[t] as usize, self.start[t + 1] as usize);
        nearest_in_lanes_upto(
            &self.x8[a..b],
            &self.y8[a..b],
            &self.z8[a..b],
            &self.ids[8 * a..8 * b],
            q,
            upto,
        )
    }
}

/// Target points per tile on a surface (tiles of 11³ cells at [`OCCUPANCY_NEAREST`]). Fewer,
/// larger tiles make the bounds pass cheaper but scan more points. Measured on 16,384 queries
/// up to a few diagonals around a sampled sphere of 16,384 points (2 threads, three spreads):
/// 48 points per tile 13–15 ms, 128 9–13 ms, 256 8–13 ms, the kd-tree 22–60 ms.
const TILE_POINTS: f64 = 256.0;

/// Eight consecutive values as one vector.
fn lanes8(c: &[f32]) -> f32x8 {
    f32x8::from(<[f32; 8]>::try_from(c).expect("chunk of 8"))
}

/// Below this many queries the work runs on the calling thread: waking the pool costs more
/// (tens of µs on a VM) than it saves.
const SERIAL_BELOW: usize = 4096;

/// Runs `work` over `cells` in tasks of about `per_task` queries (`queries` in all).
fn run_chunks(cells: &[u32], queries: usize, per_task: usize, work: impl Fn(&[u32]) + Sync + Send) {
    if queries < SERIAL_BELOW {
        work(cells);
    } else {
        cells
            .par_chunks(((cells.len() * per_task) / queries.max(1)).max(1))
            .for_each(work);
    }
}

/// Output slots of [`nearest`], written once each from parallel tasks.
#[derive(Clone, Copy)]
struct Slots {
    idx: *mut u32,
    dist: *mut f64,
}
unsafe impl Send for Slots {}
unsafe impl Sync for Slots {}

impl Slots {
    /// # Safety
    /// `i` is in bounds and written by no other task.
    unsafe fn set(&self, i: usize, j: u32, d: f64) {
        // SAFETY: guaranteed by the caller.
        unsafe {
            *self.idx.add(i) = j;
            *self.dist.add(i) = d;
        }
    }
}

/// A lower bound on the distance from `q` to any grid point outside the 3×3×3 block around
/// cell `cc`: the distance to the block's nearest face, shrunk by a few ulps so rounding can
/// never accept a point that an outside point ties with. Faces on the grid's outer boundary
/// do not count (no points lie beyond them), which also makes the bound valid for queries
/// outside the grid that were clamped into a border cell.
#[allow(clippy::needless_range_loop)] // d indexes four arrays at once
fn face_distance(g: &Grid, q: &Point3, block: &Block) -> f32 {
    let mut m = f32::INFINITY;
    for d in 0..3 {
        if block.lo[d] > 0 {
            m = m.min(q[d] - (g.origin[d] + block.lo[d] as f32 * g.h));
        }
        if block.hi[d] + 1 < g.dims[d] {
            m = m.min(g.origin[d] + (block.hi[d] + 1) as f32 * g.h - q[d]);
        }
    }
    // Cell assignment and face positions are both rounded: keep a relative safety margin.
    let scale = g.h + q.iter().fold(0f32, |a, &v| a.max(v.abs()));
    (m - 4.0 * f32::EPSILON * scale).max(0.0)
}

/// An inclusive box of cells `lo..=hi` per axis.
struct Block {
    lo: [usize; 3],
    hi: [usize; 3],
}

impl Block {
    /// The cells within `ring` cells of `cc` (Chebyshev distance), clipped to the grid.
    fn ring(g: &Grid, cc: [usize; 3], ring: usize) -> Block {
        Block {
            lo: cc.map(|c| c.saturating_sub(ring)),
            hi: [0, 1, 2].map(|d| (cc[d] + ring).min(g.dims[d] - 1)),
        }
    }

    /// Every cell of the grid.
    fn whole(g: &Grid) -> Block {
        Block {
            lo: [0; 3],
            hi: g.dims.map(|d| d - 1),
        }
    }

    /// The cells `first..first + span` per axis plus `ring` rings around them, clipped to the
    /// grid.
    fn around(g: &Grid, first: [usize; 3], span: usize, ring: usize) -> Block {
        Block {
            lo: first.map(|c| c.saturating_sub(ring)),
            hi: [0, 1, 2].map(|d| (first[d] + span - 1 + ring).min(g.dims[d] - 1)),
        }
    }
}

/// Structure-of-arrays copy of one block's points, padded to a multiple of 8 lanes with
/// points at infinity (their distance is +inf and never selected).
#[derive(Default)]
struct Candidates {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    ids: Vec<u32>,
    len: usize,
    /// The same coordinates as 8-lane vectors, so the scoring loop loads them directly.
    x8: Vec<f32x8>,
    y8: Vec<f32x8>,
    z8: Vec<f32x8>,
}

impl Candidates {
    fn gather(&mut self, g: &Grid, b: &Block) {
        self.xs.clear();
        self.ys.clear();
        self.zs.clear();
        self.ids.clear();
        let (x0, x1) = (b.lo[0], b.hi[0]);
        for z in b.lo[2]..=b.hi[2] {
            for y in b.lo[1]..=b.hi[1] {
                // Cells x0..=x1 of one (y, z) row are contiguous in the sorted order.
                let a = g.start[g.linear([x0, y, z])] as usize;
                let b = g.start[g.linear([x1, y, z]) + 1] as usize;
                self.xs.extend_from_slice(&g.xs[a..b]);
                self.ys.extend_from_slice(&g.ys[a..b]);
                self.zs.extend_from_slice(&g.zs[a..b]);
                self.ids.extend_from_slice(&g.ids[a..b]);
            }
        }
        self.len = self.xs.len();
        let padded = self.len.div_ceil(8) * 8;
        for v in [&mut self.xs, &mut self.ys, &mut self.zs] {
            v.resize(padded, f32::INFINITY);
        }
        // Padding lanes carry no point: their index is never the smallest among real ones.
        self.ids.resize(padded, u32::MAX);
        let lanes = |v: &[f32], out: &mut Vec<f32x8>| {
            out.clear();
            out.extend(v.chunks_exact(8).map(lanes8));
        };
        lanes(&self.xs, &mut self.x8);
        lanes(&self.ys, &mut self.y8);
        lanes(&self.zs, &mut self.z8);
    }

    /// The nearest candidate `(d², index)` if it is closer than `sqrt(limit)`; among equally
    /// near candidates the smallest index (the canonical answer). d² as in [`Self::score_within`].
    fn nearest_within(&self, q: &Point3, limit: f32) -> Option<(f32, u32)> {
        nearest_in_lanes_upto(&self.x8, &self.y8, &self.z8, &self.ids, q, limit)
            .filter(|&(d, _)| d < limit)
    }

    /// `(d², index)` packed into one `u64` per candidate with d² < `limit`, where d² is
    /// computed exactly like [`super::sq_dist`] (separate multiply and add, no FMA) so results
    /// match the brute-force reference bit for bit.
    fn score_within(&self, q: &Point3, limit: f32, out: &mut Vec<u64>) {
        out.clear();
        let (qx, qy, qz) = (f32x8::splat(q[0]), f32x8::splat(q[1]), f32x8::splat(q[2]));
        let lim = f32x8::splat(limit);
        for (chunk, ((&x, &y), &z)) in self.x8.iter().zip(&self.y8).zip(&self.z8).enumerate() {
            let (dx, dy, dz) = (x - qx, y - qy, z - qz);
            let d = dx * dx + dy * dy + dz * dz;
            let mut mask = d.simd_lt(lim).to_bitmask();
            if mask == 0 {
                continue;
            }
            let d = d.as_array();
            while mask != 0 {
                let j = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                out.push(pack(d[j], self.ids[chunk * 8 + j]));
            }
        }
    }
}

/// The nearest of the points held in 8-lane vectors (`ids` one per lane) to `q`: `(d², index)`,
/// the smallest index among exactly equal d² (d² as in [`Candidates::score_within`]); None as
/// soon as the first pass shows every point farther than `upto` (d² > `upto`; at exactly
/// `upto` the smallest index is still found, for ties).
fn nearest_in_lanes_upto(
    x8: &[f32x8],
    y8: &[f32x8],
    z8: &[f32x8],
    ids: &[u32],
    q: &Point3,
    upto: f32,
) -> Option<(f32, u32)> {
    let (qx, qy, qz) = (f32x8::splat(q[0]), f32x8::splat(q[1]), f32x8::splat(q[2]));
    let dist = |c: usize| {
        let (dx, dy, dz) = (x8[c] - qx, y8[c] - qy, z8[c] - qz);
        dx * dx + dy * dy + dz * dz
    };
    let mut best = f32x8::splat(f32::INFINITY);
    for c in 0..x8.len() {
        best = best.min(dist(c));
    }
    let dmin = best
        .as_array()
        .iter()
        .copied()
        .fold(f32::INFINITY, f32::min);
    if dmin > upto {
        return None;
    }
    // Second pass: the smallest index among the candidates at exactly dmin.
    let target = f32x8::splat(dmin);
    let mut id = u32::MAX;
    for c in 0..x8.len() {
        let mut mask = dist(c).simd_eq(target).to_bitmask();
        while mask != 0 {
            let j = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            id = id.min(ids[c * 8 + j]);
        }
    }
    Some((dmin, id))
}

/// `(d², index)` as one integer whose order is (distance, then index): non-negative `f32`s
/// order like their bit patterns, so plain `u64` sorting gives the canonical tie-breaking.
#[inline]
fn pack(d2: f32, index: u32) -> u64 {
    (u64::from(d2.to_bits()) << 32) | u64::from(index)
}

#[inline]
fn unpack(key: u64) -> (f32, u32) {
    (f32::from_bits((key >> 32) as u32), key as u32)
}
