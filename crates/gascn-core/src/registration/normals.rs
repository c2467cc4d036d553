//! Normals of a cloud that has none, from its neighbourhoods (for point-to-plane ICP on raw
//! partial scans).

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::cloud::{validate, Point3};
use crate::error::{Error, Result};
use crate::knn::{knn, KnnOptions};

/// Unit normal of each point: the direction of least variance of its `k` nearest neighbours
/// (itself included; PCA of their covariance), turned to point away from the cloud's
/// centroid so that normals of a closed-ish shape face outwards.
///
/// # Errors
/// [`Error::EmptyCloud`] / [`Error::NonFinite`] for unusable input; [`Error::InvalidArgument`]
/// for `k < 3` or `k` above the number of points.
pub fn estimate_normals(points: &[Point3], k: usize) -> Result<Vec<Point3>> {
    validate(points, "points")?;
    if k < 3 {
        return Err(Error::invalid("k", "a plane needs at least 3 neighbours"));
    }
    let graph = knn(points, k, &KnnOptions::default())?;
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .fold(Vector3::zeros(), |acc: Vector3<f64>, p| {
            acc + Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
        })
        / n;
    Ok((0..points.len())
        .into_par_iter()
        .map(|i| {
            let (idx, _) = graph.row(i);
            let nb: Vec<Vector3<f64>> = idx
                .iter()
                .map(|&j| {
                    let p = points[j as usize];
                    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
                })
                .collect();
            let mean = nb.iter().sum::<Vector3<f64>>() / nb.len() as f64;
            let cov = nb.iter().fold(Matrix3::zeros(), |acc, p| {
                acc + (p - mean) * (p - mean).transpose()
            });
            let eig = cov.symmetric_eigen();
            let (mut best, mut val) = (0, f64::INFINITY);
            for (c, &v) in eig.eigenvalues.iter().enumerate() {
                if v < val {
                    (best, val) = (c, v);
                }
            }
            let mut normal: Vector3<f64> = eig.eigenvectors.column(best).into_owned();
            let p = points[i];
            let out = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) - centroid;
            if normal.dot(&out) < 0.0 {
                normal = -normal;
            }
            let len = normal.norm();
            if len > 0.0 && len.is_finite() {
                normal /= len;
            } else {
                normal = Vector3::z();
            }
            [normal.x as f32, normal.y as f32, normal.z as f32]
        })
        .collect())
}
