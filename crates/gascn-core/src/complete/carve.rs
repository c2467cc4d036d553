//! Free-space carving: the predicted points a camera would have seen if they were there.
//!
//! A depth camera measures more than the surface it returns: every ray from the camera to a
//! return crosses empty space, and every ray that returned nothing in the scan (the
//! background around a segmented object) crosses empty space all the way. A completion that
//! puts points there contradicts the measurement. Where the camera centre is known (a robot
//! knows its camera's pose; a cloud in the camera's own frame has it at the origin),
//! [`free_space`] finds those points exactly, up to the scan's resolution, so the merge can
//! hand their slots to the scan ([`super::merge_observed`]'s `carved`).
//!
//! The scan is binned by direction seen from the camera (a pinhole image whose pixel is
//! [`PIXEL_SPACINGS`] × the scan's median angular spacing, so a sparse scan gets coarse
//! pixels); each pixel keeps the distance of its nearest return. A predicted point is in free
//! space when no return lies within [`WINDOW`] pixels of its direction (it projects onto the
//! background), or when it lies more than [`MARGIN_DIAGONAL`] × the prediction's size in
//! front of the nearest return around its direction. Points behind the camera's image plane
//! are never carved. No camera intrinsics are needed: the image is built from the scan itself.
//!
//! A scan cut at a table plane has lost the returns of the object's lowest band too, so the
//! carving removes some true points there; exempting everything below the lowest return was
//! measured and was worse on every protocol, the table-cut one included (it keeps the
//! prediction's spray below the object; MODEL_CARD.md).
//!
//! Without a camera, one case still has a silhouette to test against: a planar scan (a tool,
//! a pair of scissors or a board lying on a table, seen from above or below). Whatever the
//! camera's position, it looked at such an object across its plane, so the object's outline in
//! that plane is the scan's own, up to what the camera missed at the edges. [`planar_silhouette`]
//! carves the predicted points that project onto the plane well outside the scan's footprint:
//! the network's blur that fills a pair of scissors' finger holes and the gap between its
//! blades, where the camera saw the table or nothing.
//!
//! Measured on the cross-protocol set (MODEL_CARD.md, "What each part of the recipe gave").

use nalgebra::{Matrix3, SymmetricEigen};

use super::merge::{median_spacing, quantile, size, within_radius};
use crate::cloud::Point3;
use crate::error::{Error, Result};

/// Pixel size of the direction image, in units of the scan's median angular spacing: above 1
/// so a dense scan fills its own silhouette without holes between neighbouring returns.
pub const PIXEL_SPACINGS: f64 = 1.5;

/// Half-width, in pixels, of the neighbourhood a predicted point's direction is compared
/// with: the silhouette is dilated by this many pixels (sensor dropout and grazing-angle
/// losses at the edges leave gaps), and the nearest return within it is the depth test's
/// reference.
pub const WINDOW: usize = 2;

/// How far in front of the nearest observed return a predicted point must lie to be carved,
/// as a fraction of the prediction's size (its bounding-box diagonal without its stray points,
/// [`super::merge::SIZE_QUANTILE`]): sensor noise and the prediction's own blur about the
/// observed surface are not free space.
pub const MARGIN_DIAGONAL: f64 = 0.02;

/// Which of `points` lie in space the camera at `camera` saw to be empty, given what it saw
/// (`scan`): `true` = carved. All three in one frame and unit (e.g. the model's).
///
/// # Shapes
/// `points [N, 3]`, `scan [S, 3]`, `camera [3]` → `[N]`.
///
/// # Errors
/// [`Error::EmptyCloud`] / [`Error::NonFinite`] for an empty or non-finite cloud;
/// [`Error::InvalidArgument`] when `camera` is not finite, or when scan points lie behind it
/// or on it (the camera is not the one that made this scan).
pub fn free_space(points: &[Point3], scan: &[Point3], camera: [f64; 3]) -> Result<Vec<bool>> {
    crate::cloud::validate(scan, "scan")?;
    crate::cloud::validate(points, "points")?;
    if !camera.iter().all(|c| c.is_finite()) {
        return Err(Error::invalid(
            "camera",
            format!("{camera:?} is not finite"),
        ));
    }
    let sub = |p: &Point3| [0, 1, 2].map(|d| f64::from(p[d]) - camera[d]);
    // The view axis: from the camera to the scan's centroid.
    let mut axis = [0f64; 3];
    for p in scan {
        let v = sub(p);
        for d in 0..3 {
            axis[d] += v[d];
        }
    }
    let len = norm(axis);
    if len <= f64::MIN_POSITIVE {
        return Err(Error::invalid(
            "camera",
            "it sits at the scan's centroid: not the camera that made this scan",
        ));
    }
    let forward = axis.map(|a| a / len);
    let helper = if forward[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let right = unit(cross(forward, helper));
    let down = cross(forward, right);
    // (u, v) = the pinhole image coordinates at unit focal length; r = distance to the camera.
    let project = |p: &Point3| -> Option<(f64, f64, f64)> {
        let v = sub(p);
        let z = dot(v, forward);
        (z > 1e-9 * norm(v).max(f64::MIN_POSITIVE))
            .then(|| (dot(v, right) / z, dot(v, down) / z, norm(v)))
    };
    let seen: Vec<(f64, f64, f64)> = scan.iter().filter_map(project).collect();
    if seen.len() < scan.len() {
        // No coordinates in the message: the caller's frame may not be the user's.
        return Err(Error::invalid(
            "camera",
            format!(
                "{} of the scan's {} points lie behind the camera or level with it: not the \
                 camera that made this scan (give its centre in the scan's frame and units)",
                scan.len() - seen.len(),
                scan.len()
            ),
        ));
    }
    // The pixel: the median nearest-neighbour distance of the returns in the image plane.
    let plane: Vec<Point3> = seen
        .iter()
        .map(|&(u, v, _)| [u as f32, v as f32, 0.0])
        .collect();
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for &(u, v, _) in &seen {
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    if extent <= 0.0 {
        // Every return on one ray: no silhouette to test against.
        return Ok(vec![false; points.len()]);
    }
    let spacing = median_spacing(&plane)?;
    // At most ~1,024 pixels across (8 MB): a scan of exact duplicates has no spacing of its
    // own, and a camera's own image is rarely finer than that around one object.
    let pixel = (PIXEL_SPACINGS * spacing).max(extent / 1024.0);
    let pad = WINDOW as f64 + 1.0;
    let origin = [lo[0] - pad * pixel, lo[1] - pad * pixel];
    let width = ((hi[0] - lo[0]) / pixel + 2.0 * pad).ceil() as usize + 1;
    let height = ((hi[1] - lo[1]) / pixel + 2.0 * pad).ceil() as usize + 1;
    let mut nearest = vec![f64::INFINITY; width * height];
    let cell = |u: f64, v: f64| -> Option<(usize, usize)> {
        let (x, y) = ((u - origin[0]) / pixel, (v - origin[1]) / pixel);
        ((0.0..width as f64).contains(&x) && (0.0..height as f64).contains(&y))
            .then_some((x as usize, y as usize))
    };
    for &(u, v, r) in &seen {
        let (x, y) = cell(u, v).expect("a return lies inside the image built around the returns");
        let i = y * width + x;
        nearest[i] = nearest[i].min(r);
    }
    let margin = MARGIN_DIAGONAL * size(points);
    Ok(points
        .iter()
        .map(|p| {
            let Some((u, v, r)) = project(p) else {
                return false; // behind the image plane: the camera could not have seen it
            };
            let Some((x, y)) = cell(u, v) else {
                return true; // outside the image around the scan: background
            };
            let mut closest = f64::INFINITY;
            for yy in y.saturating_sub(WINDOW)..=(y + WINDOW).min(height - 1) {
                for xx in x.saturating_sub(WINDOW)..=(x + WINDOW).min(width - 1) {
                    closest = closest.min(nearest[yy * width + xx]);
                }
            }
            // No return around its direction (background), or well in front of the nearest.
            !closest.is_finite() || r < closest - margin
        })
        .collect())
}

/// A scan is planar when its thinnest extent is at most this fraction of its longest, both
/// measured between the 1 % and 99 % quantiles of the scan along its principal axes (so a few
/// stray returns do not decide). Chosen on the training data's validation split (686 views,
/// session 14): 0.06 carved too few views to matter, 0.12 and above began to take flat boxes'
/// and compact objects' true points (flat objects 14.39 → 15.9 at 0.12).
pub const PLANAR_RATIO: f64 = 0.08;

/// A predicted point is off the planar scan's footprint when no scan point lies within this
/// many of the scan's median spacings of it, in the plane...
pub const SILHOUETTE_SPACINGS: f64 = 6.0;

/// ... and none within this fraction of the scan's diagonal (the larger radius of the two
/// decides: a sparse scan leaves wide gaps between its returns, a dense one misses a rim at
/// grazing angles). Both chosen with [`PLANAR_RATIO`] on the validation split.
pub const SILHOUETTE_DIAGONAL: f64 = 0.04;

/// For a planar scan ([`PLANAR_RATIO`]): which of `points` lie off the scan's footprint in its
/// own plane (`true` = carved, as [`free_space`]); `None` when the scan is not planar (or has
/// fewer than 3 points), and nothing is carved. Both clouds in one frame and unit.
///
/// The plane is the scan's two principal axes; distances are measured in it, so a point
/// above or below the object's footprint is kept (the camera may not have seen through the
/// object to it). No camera is needed: any camera that made a planar scan looked across it.
///
/// # Shapes
/// `points [N, 3]`, `scan [S, 3]` → `[N]` or none.
///
/// # Errors
/// [`Error::EmptyCloud`] / [`Error::NonFinite`] for an empty or non-finite cloud.
pub fn planar_silhouette(points: &[Point3], scan: &[Point3]) -> Result<Option<Vec<bool>>> {
    crate::cloud::validate(scan, "scan")?;
    crate::cloud::validate(points, "points")?;
    if scan.len() < 3 {
        return Ok(None);
    }
    let n = scan.len() as f64;
    let mut mean = [0f64; 3];
    for p in scan {
        for d in 0..3 {
            mean[d] += f64::from(p[d]) / n;
        }
    }
    let centred = |p: &Point3| [0, 1, 2].map(|d| f64::from(p[d]) - mean[d]);
    let mut cov = Matrix3::<f64>::zeros();
    for p in scan {
        let q = centred(p);
        for r in 0..3 {
            for c in 0..3 {
                cov[(r, c)] += q[r] * q[c] / n;
            }
        }
    }
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = order.map(|i| {
        let v = eig.eigenvectors.column(i);
        [v[0], v[1], v[2]]
    });
    // The scan in its principal frame, projected once: the extents and the footprint both
    // come from it.
    let local = |p: &Point3| axes.map(|a| dot(centred(p), a));
    let scan_local: Vec<[f64; 3]> = scan.iter().map(local).collect();
    let extents = [0, 1, 2].map(|a| {
        let mut x: Vec<f64> = scan_local.iter().map(|q| q[a]).collect();
        let hi = quantile(&mut x, 0.99);
        hi - quantile(&mut x, 0.01)
    });
    if extents[0] <= f64::MIN_POSITIVE || extents[2] > PLANAR_RATIO * extents[0] {
        return Ok(None);
    }
    let in_plane = |q: [f64; 3]| [q[0] as f32, q[1] as f32, 0.0];
    let footprint: Vec<Point3> = scan_local.into_iter().map(in_plane).collect();
    let radius = (SILHOUETTE_SPACINGS * median_spacing(&footprint)?)
        .max(SILHOUETTE_DIAGONAL * norm(extents));
    let projected: Vec<Point3> = points.iter().map(|p| in_plane(local(p))).collect();
    let on = within_radius(&projected, &footprint, radius)?;
    Ok(Some(on.into_iter().map(|o| !o).collect()))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    a.map(|x| x / n)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The front face (z = 0, facing the camera at z = -2) of a unit square, 50 × 50 returns.
    fn front_face() -> Vec<Point3> {
        (0..2500)
            .map(|i| {
                [
                    (i % 50) as f32 / 49.0 - 0.5,
                    (i / 50) as f32 / 49.0 - 0.5,
                    0.0,
                ]
            })
            .collect()
    }

    #[test]
    fn carves_points_in_front_of_the_surface_and_off_the_silhouette() {
        let scan = front_face();
        let camera = [0.0, 0.0, -2.0];
        let points: Vec<Point3> = vec![
            [0.0, 0.0, 0.5],  // behind the observed face: unseen, kept
            [0.1, -0.2, 0.0], // on the face: kept
            [0.0, 0.0, -0.5], // in front of the face: free space
            [1.5, 0.0, 0.5],  // beside the object, where the camera saw background
            [0.0, 0.0, -3.0], // behind the camera: it could not have seen it
            [0.49, 0.0, 0.3], // just inside the silhouette's edge, behind: kept
            [0.55, 0.0, 0.3], // just outside the edge, within the dilation: kept
        ];
        let carved = free_space(&points, &scan, camera).unwrap();
        assert_eq!(carved, [false, false, true, true, false, false, false]);
    }

    /// The brute-force reference: the same rule with every return tested directly (its
    /// direction within the window's angle and in front of it by the margin).
    #[test]
    fn agrees_with_the_rule_stated_per_point_away_from_pixel_edges() {
        let scan = front_face();
        let camera = [0.0, 0.0, -2.0];
        let mut points = Vec::new();
        let mut state = 7u64;
        for _ in 0..400 {
            let mut r = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
            };
            points.push([r(), r(), r() * 0.8]);
        }
        let carved = free_space(&points, &scan, camera).unwrap();
        let margin = MARGIN_DIAGONAL * size(&points);
        for (p, &c) in points.iter().zip(&carved) {
            // Inside the face's silhouette by more than the window: carved iff in front of the
            // face by the margin. Far outside it: carved.
            let (u, v) = (
                f64::from(p[0]) / (f64::from(p[2]) + 2.0),
                f64::from(p[1]) / (f64::from(p[2]) + 2.0),
            );
            let inside = u.abs() < 0.25 * 0.9 && v.abs() < 0.25 * 0.9;
            let outside = u.abs() > 0.25 * 1.3 || v.abs() > 0.25 * 1.3;
            let r = (f64::from(p[0]).powi(2)
                + f64::from(p[1]).powi(2)
                + (f64::from(p[2]) + 2.0).powi(2))
            .sqrt();
            if inside {
                // The nearest return around the direction is about 2 / cos away.
                let face = 2.0 * r / (f64::from(p[2]) + 2.0);
                if r < face - margin - 0.05 {
                    assert!(c, "{p:?} in front of the face");
                } else if r > face - margin + 0.05 {
                    assert!(!c, "{p:?} behind the face");
                }
            } else if outside {
                assert!(c, "{p:?} off the silhouette");
            }
        }
    }

    #[test]
    fn rejects_a_camera_that_did_not_make_the_scan() {
        let scan = front_face();
        let err = free_space(&scan, &scan, [0.0, 0.0, 0.0]).unwrap_err();
        assert!(err.to_string().contains("camera"), "{err}");
        // A camera on the far side sees the face's back: every return is in front of the
        // image plane, so that is allowed; one inside the face's plane is not.
        assert!(free_space(&scan, &scan, [0.0, 0.0, 2.0]).is_ok());
        assert!(free_space(&scan, &scan, [f64::NAN, 0.0, 0.0]).is_err());
        assert!(free_space(&[], &scan, [0.0, 0.0, -2.0]).is_err());
    }

    /// A flat ring (outer radius 1, inner 0.5) sampled on a 0.02 grid, tilted out of every
    /// coordinate plane: a scissors' finger ring as a depth camera returns it.
    fn tilted_ring() -> (Vec<Point3>, impl Fn([f64; 3]) -> Point3) {
        let tilt = |p: [f64; 3]| -> Point3 {
            // Rotation about x by 0.6 rad, then about z by 0.3 rad, then a shift.
            let (s1, c1) = 0.6f64.sin_cos();
            let (s2, c2) = 0.3f64.sin_cos();
            let q = [p[0], c1 * p[1] - s1 * p[2], s1 * p[1] + c1 * p[2]];
            [
                (c2 * q[0] - s2 * q[1] + 3.0) as f32,
                (s2 * q[0] + c2 * q[1] - 1.0) as f32,
                (q[2] + 0.5) as f32,
            ]
        };
        let mut scan = Vec::new();
        for i in -50..=50 {
            for j in -50..=50 {
                let (x, y) = (f64::from(i) * 0.02, f64::from(j) * 0.02);
                let r = x.hypot(y);
                if (0.5..=1.0).contains(&r) {
                    scan.push(tilt([x, y, 0.003 * ((i * 7 + j * 3) % 5) as f64]));
                }
            }
        }
        (scan, tilt)
    }

    #[test]
    fn a_planar_scan_carves_its_holes_and_surroundings_only() {
        let (scan, tilt) = tilted_ring();
        let points = [
            [0.0, 0.0, 0.0],   // the ring's hole (radius 0.5 > 6 spacings, 4 % of ~2.8)
            [0.75, 0.0, 0.0],  // on the ring: kept
            [0.0, -0.75, 0.4], // over the ring, off its plane: kept (maybe unseen)
            [1.05, 0.0, 0.0],  // just past the rim, within the radius: kept
            [2.0, 0.5, 0.0],   // beside the ring, where the camera saw the table
        ]
        .map(&tilt);
        let carved = planar_silhouette(&points, &scan).unwrap().expect("planar");
        assert_eq!(carved, [true, false, false, false, true]);
        // The same answer as a brute-force search in the plane at the radius the rule gives:
        // spacing 0.02 → 0.12; 4 % of the diagonal of the 2 × 2 × ~0 extents, ~0.11.
        // In-plane distance: the component along the ring's normal removed.
        let n = {
            let a = tilt([0.0, 0.0, 1.0]);
            let o = tilt([0.0, 0.0, 0.0]);
            [0, 1, 2].map(|d| f64::from(a[d]) - f64::from(o[d]))
        };
        for (p, c) in points.iter().zip(&carved) {
            let q = [0, 1, 2].map(|d| f64::from(p[d]));
            let near = scan.iter().any(|s| {
                let v = [0, 1, 2].map(|d| f64::from(s[d]) - q[d]);
                let along = dot(v, n);
                (dot(v, v) - along * along).sqrt() <= 0.12
            });
            assert_eq!(*c, !near, "{p:?}");
        }
    }

    #[test]
    fn a_scan_with_depth_carves_nothing() {
        // Three faces of a cube (a box seen from a corner): not planar.
        let mut scan = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let (u, v) = (i as f32 / 29.0, j as f32 / 29.0);
                scan.extend([[u, v, 0.0], [u, 0.0, v], [0.0, u, v]]);
            }
        }
        let points = [[5.0, 5.0, 5.0], [0.5, 0.5, 0.5]];
        assert_eq!(planar_silhouette(&points, &scan).unwrap(), None);
        // The ring with every other return lifted by 0.3 (15 % of its 2.0 extent): not planar.
        let (ring, _) = tilted_ring();
        let thick: Vec<Point3> = ring
            .iter()
            .enumerate()
            .map(|(i, p)| [p[0], p[1], p[2] + 0.3 * (i % 2) as f32])
            .collect();
        assert_eq!(planar_silhouette(&points, &thick).unwrap(), None);
        assert!(planar_silhouette(&points, &ring[..2]).unwrap().is_none());
        assert!(planar_silhouette(&[], &ring).is_err());
        assert!(planar_silhouette(&points, &[[f32::NAN, 0.0, 0.0]; 4]).is_err());
    }
}
