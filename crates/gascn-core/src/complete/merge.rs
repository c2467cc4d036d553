//! Putting the observed points back into a completion.
//!
//! The network regenerates the whole object, including the part the sensor saw; where the scan
//! exists it is more accurate than any prediction of it. [`merge_observed`] keeps the predicted
//! points only where the scan has no returns and fills the rest of the budget with the scan
//! itself, so the output keeps the completion's size (a user asked for N points gets N) and
//! every observed region is exactly the measurement.

use crate::cloud::Point3;
use crate::error::{Error, Result};
use crate::knn::KdIndex;

/// A completion with the scan merged in.
#[derive(Debug, Clone, PartialEq)]
pub struct Merged {
    /// `[N]` points: the predicted points away from the scan, then scan points.
    pub points: Vec<Point3>,
    /// `[N]` unit normals: the prediction's own, and for a scan point the normal of its
    /// nearest predicted point (the scan has none of its own).
    pub normals: Option<Vec<Point3>>,
    /// How many of `points` are predicted (the rest are observed).
    pub predicted: usize,
    /// For each observed point (`points[predicted..]`), its index in the scan, so a caller
    /// can substitute the scan's exact (e.g. float64) coordinates.
    pub source: Vec<usize>,
}

/// Replaces the predicted points that lie on the observed surface by observed points.
///
/// A predicted point is dropped when a scan point lies within `radius` of it (the scan covers
/// that spot); the dropped count is then refilled with scan points, chosen evenly over the scan
/// by a seeded shuffle (with repetition only when the scan has fewer points than are needed).
/// `radius = None` uses 1.5 × the median spacing of the prediction (its distance to its
/// nearest predicted neighbour), so "covered" means "closer than the prediction's own
/// resolution". Deterministic for a seed.
///
/// # Shapes
/// `fine [N, 3]`, `normals [N, 3]` (optional), `scan [S, 3]` → `[N, 3]` (same N).
///
/// # Errors
/// [`Error::EmptyCloud`] / [`Error::NonFinite`] for an empty or non-finite cloud;
/// [`Error::Shape`] when `normals` is not `[N, 3]`; [`Error::InvalidArgument`] for a radius
/// that is not positive and finite.
pub fn merge_observed(
    fine: &[Point3],
    normals: Option<&[Point3]>,
    scan: &[Point3],
    radius: Option<f32>,
    seed: u64,
) -> Result<Merged> {
    if let Some(n) = normals {
        if n.len() != fine.len() {
            return Err(Error::Shape {
                name: "normals",
                expected: format!("[{}, 3]", fine.len()),
                got: format!("[{}, 3]", n.len()),
            });
        }
    }
    let fine_index = KdIndex::build(fine)?;
    let scan_index = KdIndex::build(scan)?;
    let radius = match radius {
        Some(r) if r.is_finite() && r > 0.0 => f64::from(r),
        Some(r) => {
            return Err(Error::invalid(
                "radius",
                format!("{r} is not positive and finite"),
            ))
        }
        None => 1.5 * median_spacing(fine, &fine_index)?,
    };
    let to_scan = scan_index.nearest(fine)?;
    let kept: Vec<usize> = (0..fine.len())
        .filter(|&i| to_scan.distances[i] > radius)
        .collect();
    let needed = fine.len() - kept.len();
    let fill = spread(scan.len(), needed, seed);
    let mut points: Vec<Point3> = kept.iter().map(|&i| fine[i]).collect();
    points.extend(fill.iter().map(|&j| scan[j]));
    let normals = match normals {
        None => None,
        Some(n) => {
            let mut out: Vec<Point3> = kept.iter().map(|&i| n[i]).collect();
            if !fill.is_empty() {
                let fill_points: Vec<Point3> = fill.iter().map(|&j| scan[j]).collect();
                let to_fine = fine_index.nearest(&fill_points)?;
                out.extend(to_fine.indices.iter().map(|&i| n[i as usize]));
            }
            Some(out)
        }
    };
    Ok(Merged {
        points,
        normals,
        predicted: kept.len(),
        source: fill,
    })
}

/// The median distance from a point of `cloud` to its nearest other point.
fn median_spacing(cloud: &[Point3], index: &KdIndex) -> Result<f64> {
    if cloud.len() < 2 {
        return Ok(f64::MIN_POSITIVE);
    }
    let nn = index.knn(cloud, 2)?;
    let mut d: Vec<f32> = (0..cloud.len()).map(|i| nn.row(i).1[1].sqrt()).collect();
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
    Ok(f64::from(*m).max(f64::MIN_POSITIVE))
}

/// `count` indices into `0..n`: every index once per full pass, in a seeded order, so the
/// chosen scan points cover the scan evenly rather than clustering.
fn spread(n: usize, count: usize, seed: u64) -> Vec<usize> {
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A 40 × 40 grid on the unit square (spacing 1/39).
    fn grid(z: f32) -> Vec<Point3> {
        (0..1600)
            .map(|i| [(i % 40) as f32 / 39.0, (i / 40) as f32 / 39.0, z])
            .collect()
    }

    #[test]
    fn observed_region_is_replaced_and_the_size_kept() {
        let fine = grid(0.0);
        let normals = vec![[0.0, 0.0, 1.0]; fine.len()];
        // The scan sees the left half of the square, slightly off the prediction.
        let scan: Vec<Point3> = grid(0.001).into_iter().filter(|p| p[0] < 0.5).collect();
        let m = merge_observed(&fine, Some(&normals), &scan, None, 3).unwrap();
        assert_eq!(m.points.len(), fine.len());
        assert_eq!(m.normals.as_ref().unwrap().len(), fine.len());
        // Predicted points kept are the unseen right half (plus the seam within the radius).
        assert!(m.predicted > 700 && m.predicted < 900, "{}", m.predicted);
        assert!(m.points[..m.predicted].iter().all(|p| p[0] > 0.45));
        let observed = &m.points[m.predicted..];
        assert!(observed.iter().all(|p| p[2] == 0.001 && p[0] < 0.5));
        // Refilled evenly: more slots (the seam column too) than scan points, so every scan
        // point is used before any is repeated.
        assert!(observed.len() > scan.len());
        let mut seen: Vec<[u32; 3]> = observed.iter().map(|p| p.map(f32::to_bits)).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), scan.len());
        assert_eq!(
            m,
            merge_observed(&fine, Some(&normals), &scan, None, 3).unwrap()
        );
    }

    #[test]
    fn a_scan_far_from_the_prediction_changes_nothing() {
        let fine = grid(0.0);
        let scan = grid(5.0);
        let m = merge_observed(&fine, None, &scan, None, 0).unwrap();
        assert_eq!(m.points, fine);
        assert_eq!(m.predicted, fine.len());
        assert!(m.normals.is_none());
    }

    #[test]
    fn a_small_scan_repeats_its_points_and_bad_input_is_an_error() {
        let fine = grid(0.0);
        let scan = vec![[0.5, 0.5, 0.0], [0.25, 0.25, 0.0]];
        let m = merge_observed(&fine, None, &scan, Some(0.3), 1).unwrap();
        assert_eq!(m.points.len(), fine.len());
        assert!(m.predicted < fine.len());
        assert!(merge_observed(&fine, None, &[], None, 0).is_err());
        assert!(merge_observed(&fine, None, &scan, Some(0.0), 0).is_err());
        assert!(merge_observed(&fine, Some(&scan), &scan, None, 0).is_err());
        let nan = vec![[f32::NAN, 0.0, 0.0]];
        assert!(merge_observed(&fine, None, &nan, None, 0).is_err());
    }
}
