//! Rigid registration: point-to-point and point-to-plane ICP (the paper's §6.3 study
//! registers completed clouds with it).
//!
//! Each iteration pairs every source point with its nearest destination point (our kd-tree,
//! [`KdIndex`], built once), rejects pairs beyond [`IcpOptions::max_distance`] and outside the
//! closest [`IcpOptions::trim`] fraction, and solves for the rigid motion in closed form:
//!
//! - point-to-point: Kabsch/Umeyama without scale — the SVD of the 3×3 cross-covariance of the
//!   centred pairs, with the sign fix that keeps `det R = +1`;
//! - point-to-plane: minimises `Σ ((R p + t − q)·n_q)²` linearised in a small rotation
//!   (Low 2004): a 6×6 normal-equation solve per iteration (Cholesky), the rotation applied
//!   exactly with Rodrigues' formula so the transform stays orthonormal.
//!
//! Arithmetic is in `f64`. ICP stops when the relative change of the inlier RMSE falls below
//! [`IcpOptions::tolerance`] or after [`IcpOptions::max_iterations`]. Degenerate input — too
//! few points, all points on a line, no inliers, a singular point-to-plane system — is an
//! [`Error::InvalidArgument`] that says which, never NaN.

mod normals;
pub mod study;

pub use normals::estimate_normals;

use nalgebra::{Matrix3, Matrix4, Matrix6, Rotation3, Unit, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::cloud::{validate, Point3};
use crate::error::{Error, Result};
use crate::knn::KdIndex;

/// The error ICP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IcpMethod {
    /// Distances between paired points.
    #[default]
    PointToPoint,
    /// Distances from source points to the destination's tangent planes (needs destination
    /// normals; estimated from neighbours when not given).
    PointToPlane,
}

impl IcpMethod {
    /// `point-to-point` or `point-to-plane`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            IcpMethod::PointToPoint => "point-to-point",
            IcpMethod::PointToPlane => "point-to-plane",
        }
    }
}

impl std::fmt::Display for IcpMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for IcpMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().replace('_', "-").as_str() {
            "point-to-point" | "p2p" => Ok(IcpMethod::PointToPoint),
            "point-to-plane" | "p2l" | "p2plane" => Ok(IcpMethod::PointToPlane),
            _ => Err(Error::invalid(
                "method",
                format!("unknown ICP method {s:?}; expected point-to-point or point-to-plane"),
            )),
        }
    }
}

/// ICP settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpOptions {
    /// The error minimised (default point-to-point).
    pub method: IcpMethod,
    /// Iteration cap (default 50).
    pub max_iterations: usize,
    /// Stop when the inlier RMSE changes by less than this fraction between iterations
    /// (default 1e-6).
    pub tolerance: f64,
    /// Reject pairs farther apart than this, in the clouds' units (default: none).
    pub max_distance: Option<f64>,
    /// Keep only this fraction of the closest pairs each iteration, in `(0, 1]` (trimmed ICP,
    /// robust to partial overlap; default 1 = all).
    pub trim: f64,
    /// Starting transform (source → destination, row-major 4×4). `None`: translate the
    /// source centroid onto the destination centroid.
    pub init: Option<[[f64; 4]; 4]>,
    /// Neighbours used to estimate destination normals for point-to-plane when none are given
    /// (default 20).
    pub normal_neighbours: usize,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions {
            method: IcpMethod::PointToPoint,
            max_iterations: 50,
            tolerance: 1e-6,
            max_distance: None,
            trim: 1.0,
            init: None,
            normal_neighbours: 20,
        }
    }
}

/// The result of [`icp`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Registration {
    /// Source → destination rigid transform, row-major 4×4 (`dst ≈ R·src + t`).
    pub transform: [[f64; 4]; 4],
    /// RMSE of the inlier pairs after the last iteration (point distances, in the clouds'
    /// units, for both methods).
    pub rmse: f64,
    /// Fraction of source points that were inliers in the last iteration.
    pub inlier_fraction: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the tolerance was reached before the iteration cap.
    pub converged: bool,
}

impl Registration {
    /// Applies the transform to points.
    #[must_use]
    pub fn apply(&self, points: &[Point3]) -> Vec<Point3> {
        transform_points(&self.transform, points)
    }
}

/// `M · p` for every point (row-major 4×4 rigid `M`).
#[must_use]
pub fn transform_points(m: &[[f64; 4]; 4], points: &[Point3]) -> Vec<Point3> {
    points
        .iter()
        .map(|p| {
            let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            [0, 1, 2].map(|r| (m[r][0] * x + m[r][1] * y + m[r][2] * z + m[r][3]) as f32)
        })
        .collect()
}

/// `R·v` for every vector (the rotation part of `m`; normals).
#[must_use]
pub fn rotate_vectors(m: &[[f64; 4]; 4], vectors: &[Point3]) -> Vec<Point3> {
    vectors
        .iter()
        .map(|v| {
            let (x, y, z) = (f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            [0, 1, 2].map(|r| (m[r][0] * x + m[r][1] * y + m[r][2] * z) as f32)
        })
        .collect()
}

fn to_matrix(m: &[[f64; 4]; 4]) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[r][c])
}

fn from_matrix(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m[(r, c)];
        }
    }
    out
}

fn rigid(r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

fn v64(p: &Point3) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// The rigid motion minimising `Σ ‖R a_i + t − b_i‖²` (Kabsch; `det R = +1`).
///
/// # Errors
/// [`Error::InvalidArgument`] for fewer than 3 pairs or pairs whose source points are
/// collinear (the rotation about that line is undetermined).
pub fn rigid_fit(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Result<Matrix4<f64>> {
    if a.len() != b.len() || a.len() < 3 {
        return Err(Error::invalid(
            "points",
            format!(
                "a rigid fit needs at least 3 point pairs, got {}",
                a.len().min(b.len())
            ),
        ));
    }
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    let mut spread = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        let (pa, qb) = (p - ca, q - cb);
        h += pa * qb.transpose();
        spread += pa * pa.transpose();
    }
    check_scatter(&spread)?;
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(Error::invalid(
            "points",
            "SVD of the cross-covariance failed",
        ));
    };
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let t = cb - r * ca;
    Ok(rigid(&r, &t))
}

/// Collinear (or coincident) points: the second eigenvalue of their scatter vanishes.
fn check_scatter(spread: &Matrix3<f64>) -> Result<()> {
    let eig = spread.symmetric_eigen();
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(|x, y| y.total_cmp(x));
    if ev[0] <= 0.0 || ev[1] <= 1e-12 * ev[0] {
        return Err(Error::invalid(
            "points",
            "the source points are collinear or coincide: the rotation is undetermined",
        ));
    }
    Ok(())
}

fn check_spread(points: &[Vector3<f64>]) -> Result<()> {
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let spread = points.iter().fold(Matrix3::zeros(), |acc, p| {
        acc + (p - c) * (p - c).transpose()
    });
    check_scatter(&spread)
}

/// One point-to-plane step: the rigid update (applied after `current`) minimising the
/// linearised plane distances of the pairs.
fn point_to_plane_step(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    normals: &[Vector3<f64>],
) -> Result<Matrix4<f64>> {
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    for ((p, q), n) in src.iter().zip(dst).zip(normals) {
        let c = p.cross(n);
        let row = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        let r = (q - p).dot(n);
        ata += row * row.transpose();
        atb += row * r;
    }
    let Some(chol) = ata.cholesky() else {
        return Err(Error::invalid(
            "points",
            "point-to-plane ICP is degenerate here (the planes do not constrain all six degrees \
             of freedom, e.g. a single plane); use point-to-point",
        ));
    };
    let x = chol.solve(&atb);
    let omega = Vector3::new(x[0], x[1], x[2]);
    let angle = omega.norm();
    let r = if angle > 0.0 {
        Rotation3::from_axis_angle(&Unit::new_normalize(omega), angle).into_inner()
    } else {
        Matrix3::identity()
    };
    Ok(rigid(&r, &Vector3::new(x[3], x[4], x[5])))
}

/// Registers `src` onto `dst`: the rigid transform with `dst ≈ T·src`.
///
/// `dst_normals` (unit, `[M, 3]`) are used by point-to-plane; without them they are
/// estimated from `options.normal_neighbours` neighbours (PCA). Point-to-point ignores them.
///
/// # Errors
/// [`Error::EmptyCloud`] / [`Error::NonFinite`] for unusable clouds; [`Error::InvalidArgument`]
/// for bad options, fewer than 3 source points (6 for point-to-plane), normals of the wrong
/// count, collinear sources, an iteration that keeps no inlier, or a degenerate
/// point-to-plane system.
pub fn icp(
    src: &[Point3],
    dst: &[Point3],
    dst_normals: Option<&[Point3]>,
    options: &IcpOptions,
) -> Result<Registration> {
    validate(src, "source")?;
    validate(dst, "destination")?;
    check_options(options)?;
    let min_src = match options.method {
        IcpMethod::PointToPoint => 3,
        IcpMethod::PointToPlane => 6,
    };
    if src.len() < min_src || dst.len() < 3 {
        return Err(Error::invalid(
            "points",
            format!(
                "ICP needs at least {min_src} source and 3 destination points, got {} and {}",
                src.len(),
                dst.len()
            ),
        ));
    }
    let normals: Option<Vec<Vector3<f64>>> = match options.method {
        IcpMethod::PointToPoint => None,
        IcpMethod::PointToPlane => {
            let n = match dst_normals {
                Some(n) if n.len() == dst.len() => n.to_vec(),
                Some(n) => {
                    return Err(Error::invalid(
                        "dst_normals",
                        format!("{} normals for {} destination points", n.len(), dst.len()),
                    ))
                }
                None => estimate_normals(dst, options.normal_neighbours.min(dst.len()))?,
            };
            Some(n.iter().map(v64).collect())
        }
    };
    check_spread(&src.iter().map(v64).collect::<Vec<_>>())?;
    let index = KdIndex::build(dst)?;
    let dst64: Vec<Vector3<f64>> = dst.iter().map(v64).collect();
    let src64: Vec<Vector3<f64>> = src.iter().map(v64).collect();
    let mut current = match &options.init {
        Some(m) => to_matrix(m),
        None => {
            let cs = src64.iter().sum::<Vector3<f64>>() / src64.len() as f64;
            let cd = dst64.iter().sum::<Vector3<f64>>() / dst64.len() as f64;
            rigid(&Matrix3::identity(), &(cd - cs))
        }
    };
    let mut prev_rmse = f64::INFINITY;
    let mut last = (f64::NAN, 0.0);
    let mut converged = false;
    let mut iterations = 0;
    for _ in 0..options.max_iterations {
        iterations += 1;
        let moved: Vec<Vector3<f64>> = src64
            .iter()
            .map(|p| (current * p.push(1.0)).xyz())
            .collect();
        let moved32: Vec<Point3> = moved
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32])
            .collect();
        let near = index.nearest(&moved32)?;
        let pairs = select_inliers(&near.distances, options);
        if pairs.len() < min_src {
            return Err(Error::invalid(
                "points",
                format!(
                    "only {} correspondences within the distance and trim limits; loosen \
                     max_distance / trim or give a better initial transform",
                    pairs.len()
                ),
            ));
        }
        let a: Vec<Vector3<f64>> = pairs.iter().map(|&i| moved[i]).collect();
        let b: Vec<Vector3<f64>> = pairs
            .iter()
            .map(|&i| dst64[near.indices[i] as usize])
            .collect();
        let rmse = inlier_rmse(&near.distances, &pairs);
        last = (rmse, pairs.len() as f64 / src.len() as f64);
        if rmse == 0.0
            || (prev_rmse.is_finite() && (prev_rmse - rmse).abs() <= options.tolerance * prev_rmse)
        {
            converged = true;
            break;
        }
        prev_rmse = rmse;
        let step = match &normals {
            None => rigid_fit(&a, &b)?,
            Some(ns) => {
                let n: Vec<Vector3<f64>> = pairs
                    .iter()
                    .map(|&i| ns[near.indices[i] as usize])
                    .collect();
                point_to_plane_step(&a, &b, &n)?
            }
        };
        current = step * current;
    }
    // Report the error of the final transform, not of the one before the last step.
    if !converged {
        let moved32 = transform_points(&from_matrix(&current), src);
        let near = index.nearest(&moved32)?;
        let pairs = select_inliers(&near.distances, options);
        if !pairs.is_empty() {
            last = (
                inlier_rmse(&near.distances, &pairs),
                pairs.len() as f64 / src.len() as f64,
            );
        }
    }
    let transform = from_matrix(&current);
    if transform.iter().flatten().any(|v| !v.is_finite()) || !last.0.is_finite() {
        return Err(Error::invalid(
            "points",
            "ICP diverged to a non-finite transform",
        ));
    }
    Ok(Registration {
        transform,
        rmse: last.0,
        inlier_fraction: last.1,
        iterations,
        converged,
    })
}

fn check_options(o: &IcpOptions) -> Result<()> {
    if o.max_iterations == 0 {
        return Err(Error::invalid("max_iterations", "must be at least 1"));
    }
    if !(o.tolerance.is_finite() && o.tolerance >= 0.0) {
        return Err(Error::invalid("tolerance", "must be finite and ≥ 0"));
    }
    if !(o.trim > 0.0 && o.trim <= 1.0) {
        return Err(Error::invalid(
            "trim",
            format!("{} is not in (0, 1]", o.trim),
        ));
    }
    if let Some(d) = o.max_distance {
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::invalid(
                "max_distance",
                format!("{d} is not positive"),
            ));
        }
    }
    if let Some(m) = &o.init {
        let mm = to_matrix(m);
        let r = mm.fixed_view::<3, 3>(0, 0).into_owned();
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        if m.iter().flatten().any(|v| !v.is_finite())
            || ortho > 1e-4
            || (r.determinant() - 1.0).abs() > 1e-4
            || m[3] != [0.0, 0.0, 0.0, 1.0]
        {
            return Err(Error::invalid("init", "not a rigid 4×4 transform"));
        }
    }
    if o.normal_neighbours < 3 {
        return Err(Error::invalid("normal_neighbours", "must be at least 3"));
    }
    Ok(())
}

/// Root-mean-square of the correspondence distances of `pairs` (non-empty), in the clouds' units.
fn inlier_rmse(distances: &[f64], pairs: &[usize]) -> f64 {
    (pairs.iter().map(|&i| distances[i].powi(2)).sum::<f64>() / pairs.len() as f64).sqrt()
}

/// Indices of the pairs kept: within `max_distance`, then the closest `trim` fraction.
fn select_inliers(distances: &[f64], o: &IcpOptions) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..distances.len())
        .filter(|&i| o.max_distance.is_none_or(|m| distances[i] <= m))
        .collect();
    if o.trim < 1.0 && !idx.is_empty() {
        let keep = ((idx.len() as f64 * o.trim).ceil() as usize).max(1);
        idx.sort_by(|&x, &y| distances[x].total_cmp(&distances[y]).then(x.cmp(&y)));
        idx.truncate(keep);
        idx.sort_unstable();
    }
    idx
}

/// Rotation error in degrees and translation error (clouds' units) between two rigid
/// transforms: the angle of `R_est Rᵀ_true` and `‖t_est − t_true‖`.
#[must_use]
pub fn transform_error(estimate: &[[f64; 4]; 4], truth: &[[f64; 4]; 4]) -> (f64, f64) {
    let (e, t) = (to_matrix(estimate), to_matrix(truth));
    let re = e.fixed_view::<3, 3>(0, 0).into_owned();
    let rt = t.fixed_view::<3, 3>(0, 0).into_owned();
    let cos = (((re * rt.transpose()).trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let dt = (e.fixed_view::<3, 1>(0, 3) - t.fixed_view::<3, 1>(0, 3)).norm();
    (cos.acos().to_degrees(), dt)
}

#[cfg(test)]
mod tests;
