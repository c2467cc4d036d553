//! Choosing a subset of a cloud's points.
//!
//! A depth camera's scan is dense where a surface is near the camera or faces it and sparse
//! where it is far or grazing, so a uniform draw of its points copies that bias: the sparse
//! parts stay sparse. [`spread_evenly`] draws a subset spread over the space the cloud
//! occupies instead; `complete` uses it for the scan points it puts back into a completion.

use crate::cloud::Point3;

/// `count` indices into `0..n`: every index once per full pass, in a seeded order (an index
/// repeats only when `count > n`; empty when `n = 0`).
#[must_use]
pub fn spread(n: usize, count: usize, seed: u64) -> Vec<usize> {
    use rand::{seq::SliceRandom, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(count);
    let mut order: Vec<usize> = (0..n).collect();
    while out.len() < count && n > 0 {
        order.shuffle(&mut rng);
        out.extend(order.iter().take(count - out.len()));
    }
    out
}

/// Bits per axis of [`spread_evenly`]'s voxel codes: voxels down to 1/1,024 of the scan's
/// largest extent, finer than any refill needs (16,384 points on a surface fill ~2⁷ voxels a
/// side).
const VOXEL_BITS: u32 = 10;

/// `keys` (a 30-bit code in the high half, an index in the low half, indices ascending) sorted
/// by code, stably: three counting-sort passes of 10 bits. Written here because the crates we
/// use have no radix sort; with `sort_unstable` the whole draw from a 76,000-point scan took
/// 3.5 ms, with this 2.1 ms.
fn sort_by_code(mut keys: Vec<u64>) -> Vec<u64> {
    let mut out = vec![0u64; keys.len()];
    for pass in 0..3 {
        let digit = |k: u64| ((k >> (32 + 10 * pass)) & 0x3ff) as usize;
        let mut start = [0usize; 1025];
        for &k in &keys {
            start[digit(k) + 1] += 1;
        }
        for d in 0..1024 {
            start[d + 1] += start[d];
        }
        for &k in &keys {
            out[start[digit(k)]] = k;
            start[digit(k)] += 1;
        }
        std::mem::swap(&mut keys, &mut out);
    }
    keys
}

/// The low 10 bits of `v` spread to every third bit (bit i → bit 3i), for Morton codes.
fn part_by_two(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// `count` distinct indices into `scan` (when `count ≤ scan.len()`) spread over the space it
/// occupies rather than over its points.
///
/// A scan's density follows the camera — surfaces near it or facing it are dense, grazing ones
/// sparse — so a uniform draw of its points leaves the sparse parts thinly covered. Here the
/// scan is binned into the finest octree voxels (the largest extent halved `level` times) of
/// which at most `count` are occupied; every voxel gives one point before any gives a second,
/// and so on, the points of a voxel and the voxels of the last round chosen by a seeded
/// shuffle. On the training data's validation split (606 views, raw outputs of the session-4
/// weights; the test set played no part) the delivered output moved from CD-L1/diag ×1e3
/// 12.97 / F@1 % diag 0.584 (a uniform draw) to 12.93 / 0.586, no group worse.
///
/// `count ≥ scan.len()` uses every point once per pass instead ([`spread`]). Linear in the
/// scan's size (a counting sort of its voxel codes): ~2 ms for 76,000 points on one core of
/// the development machine. Deterministic for a seed. Coordinates are expected finite
/// (validated clouds).
#[must_use]
pub fn spread_evenly(scan: &[Point3], count: usize, seed: u64) -> Vec<usize> {
    use rand::{seq::SliceRandom, SeedableRng};
    let n = scan.len();
    if count >= n || count == 0 {
        return spread(n, count, seed);
    }
    let Some((lo, hi)) = crate::cloud::bounds(scan) else {
        return Vec::new();
    };
    let lo = lo.map(f64::from);
    let extent = (0..3)
        .map(|d| f64::from(hi[d]) - lo[d])
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let side = f64::from(1u32 << VOXEL_BITS);
    let top = (1u32 << VOXEL_BITS) - 1;
    // Morton code of the finest voxel: the codes of coarser voxels are its prefixes, so after
    // one sort every voxel of every level is a contiguous run.
    let scale = side / extent;
    let code = |p: &Point3| -> u32 {
        let q =
            [0, 1, 2].map(|d| part_by_two((((f64::from(p[d]) - lo[d]) * scale) as u32).min(top)));
        (q[0] << 2) | (q[1] << 1) | q[2]
    };
    // (code, index) packed in one u64, sorted by code (ties by index).
    let keyed = sort_by_code(
        scan.iter()
            .enumerate()
            .map(|(i, p)| (u64::from(code(p)) << 32) | i as u64)
            .collect(),
    );
    // Occupied voxels per level in one pass: neighbours in the sorted order first differ at
    // the level of their codes' first differing bit triple.
    let mut splits = [0usize; VOXEL_BITS as usize + 1];
    for w in keyed.windows(2) {
        let diff = ((w[0] ^ w[1]) >> 32) as u32;
        if diff != 0 {
            let common = (diff.leading_zeros() - (32 - 3 * VOXEL_BITS)) / 3;
            splits[common as usize + 1] += 1;
        }
    }
    let shift = |level: u32| 3 * (VOXEL_BITS - level);
    // Occupancy grows with the level; level 0 is one voxel (≤ count).
    let mut occupied = 1;
    let mut level = 0;
    for l in 1..=VOXEL_BITS {
        occupied += splits[l as usize];
        if occupied > count {
            break;
        }
        level = l;
    }
    let s = shift(level);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // Each point's rank within its voxel, after a seeded shuffle of the voxel's points.
    let mut rank = vec![0u32; n];
    let mut max_rank = 0u32;
    let mut keyed = keyed;
    let mut start = 0;
    while start < n {
        let voxel = keyed[start] >> (32 + s);
        let end = start + keyed[start..].partition_point(|k| k >> (32 + s) == voxel);
        keyed[start..end].shuffle(&mut rng);
        for (r, k) in keyed[start..end].iter().enumerate() {
            rank[(k & u64::from(u32::MAX)) as usize] = r as u32;
        }
        max_rank = max_rank.max((end - start - 1) as u32);
        start = end;
    }
    // Whole rounds while they fit, then a seeded choice among the next round's points.
    let mut per_rank = vec![0usize; max_rank as usize + 1];
    for &r in &rank {
        per_rank[r as usize] += 1;
    }
    let (mut full, mut taken) = (0usize, 0usize);
    while full < per_rank.len() && taken + per_rank[full] <= count {
        taken += per_rank[full];
        full += 1;
    }
    let mut out: Vec<usize> = (0..n).filter(|&i| (rank[i] as usize) < full).collect();
    let mut last: Vec<usize> = (0..n).filter(|&i| rank[i] as usize == full).collect();
    let rest = count - out.len();
    let (chosen, _) = last.partial_shuffle(&mut rng, rest);
    out.extend_from_slice(chosen);
    debug_assert_eq!(out.len(), count);
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::knn;

    /// The nearest-point distance from every point of `cloud` to `chosen`, by brute force,
    /// ascending.
    fn gaps(cloud: &[Point3], chosen: &[Point3]) -> Vec<f64> {
        let mut d: Vec<f64> = cloud
            .iter()
            .map(|p| {
                chosen
                    .iter()
                    .map(|c| knn::dist_f64(p, c))
                    .fold(f64::MAX, f64::min)
            })
            .collect();
        d.sort_by(f64::total_cmp);
        d
    }

    #[test]
    fn a_sparse_part_of_a_cloud_is_covered_as_well_as_a_dense_one() {
        use rand::{RngExt, SeedableRng};
        // One unit square: its left half scanned 40× denser than its right half.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let scan: Vec<Point3> = (0..20_500)
            .map(|i| {
                let x: f32 = rng.random::<f32>() * 0.5;
                [if i < 20_000 { x } else { 0.5 + x }, rng.random(), 0.0]
            })
            .collect();
        let count = 1000;
        let even = spread_evenly(&scan, count, 3);
        assert_eq!(even.len(), count);
        let mut unique = even.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(
            unique.len(),
            count,
            "no point is repeated while the scan has enough"
        );
        let right = even.iter().filter(|&&i| i >= 20_000).count();
        // A uniform draw of points gives the sparse half ~2.4 % of them; its area is half.
        assert!(right > count / 4, "{right} of {count} on the sparse half");
        // Coverage of the square (probed on a 40 × 40 grid): the 95th percentile of the
        // distance to the chosen points is less than half a uniform draw's.
        let pick = |idx: &[usize]| idx.iter().map(|&i| scan[i]).collect::<Vec<_>>();
        let uniform = spread(scan.len(), count, 3);
        let probes: Vec<Point3> = (0..1600)
            .map(|i| [(i % 40) as f32 / 39.0, (i / 40) as f32 / 39.0, 0.0])
            .collect();
        let q = |d: Vec<f64>| d[d.len() * 95 / 100];
        let (qe, qu) = (
            q(gaps(&probes, &pick(&even))),
            q(gaps(&probes, &pick(&uniform))),
        );
        assert!(
            qe < 0.5 * qu,
            "95th percentile gap {qe} (even) vs {qu} (uniform)"
        );
        // Deterministic for a seed, another seed another choice.
        assert_eq!(spread_evenly(&scan, count, 3), even);
        assert_ne!(spread_evenly(&scan, count, 4), even);
        // Every point once per pass when more are needed than the scan has.
        let all = spread_evenly(&scan[..100], 250, 1);
        for i in 0..100 {
            let c = all.iter().filter(|&&j| j == i).count();
            assert!((2..=3).contains(&c), "point {i} used {c} times");
        }
        assert!(spread_evenly(&scan, 0, 1).is_empty());
        // A scan of one repeated point: every voxel level has one voxel.
        assert_eq!(spread_evenly(&[[1.0, 2.0, 3.0]; 10], 4, 1).len(), 4);
    }

    #[test]
    fn morton_codes_and_their_sort_match_the_plain_definitions() {
        use rand::{RngExt, SeedableRng};
        for v in [0u32, 1, 2, 3, 5, 777, 1023] {
            let mut plain = 0;
            for b in 0..10 {
                plain |= ((v >> b) & 1) << (3 * b);
            }
            assert_eq!(part_by_two(v), plain, "{v}");
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let keys: Vec<u64> = (0..5000u64)
            .map(|i| (u64::from(rng.random_range(0..1u32 << 30)) << 32) | i)
            .collect();
        let mut reference = keys.clone();
        reference.sort_unstable();
        assert_eq!(sort_by_code(keys), reference);
    }
}
