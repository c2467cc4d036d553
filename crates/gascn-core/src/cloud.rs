//! The point-cloud value type shared by I/O, metrics and the model, and input validation.

use crate::error::{Error, Result};

/// One 3D point or vector, `[x, y, z]` (metres for scans, normalized units inside the model).
pub type Point3 = [f32; 3];

/// One 3D point in double precision, `[x, y, z]`: coordinates far from the origin (UTM-like
/// survey and lidar data around 1e6 m) that float32 would quantise (to 0.0625 at 1e6).
pub type Point3d = [f64; 3];

/// A point cloud with optional per-point attributes.
///
/// `normals` and `colors`, when present, have exactly `points.len()` entries; readers and
/// [`PointCloud::new`] guarantee it.
///
/// **Precision.** `points` are float32. When the source stored float64 coordinates (a PLY
/// `double`, a PCD `F 8`, an NPY `<f8` array, XYZ text with more digits than float32 holds),
/// the readers also keep the exact values in `points_f64`, and `points` holds the same
/// positions rounded to float32. Writers store float64 coordinates exactly when `points_f64`
/// is present, so a float64 file stays float64. Code that moves `points` must set or clear
/// `points_f64` too ([`PointCloud::set_points`]); writers refuse a cloud whose two disagree.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// Point positions, `[N, 3]` (float32; see `points_f64`).
    pub points: Vec<Point3>,
    /// The exact float64 positions `[N, 3]` when the source had them; `points[i]` is
    /// `points_f64[i]` rounded to float32.
    pub points_f64: Option<Vec<Point3d>>,
    /// Unit surface normals, `[N, 3]`, if the source had them.
    pub normals: Option<Vec<Point3>>,
    /// RGB colours, `[N, 3]` in 0..=255, if the source had them.
    pub colors: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    /// A cloud of bare points.
    #[must_use]
    pub fn from_points(points: Vec<Point3>) -> Self {
        PointCloud {
            points,
            points_f64: None,
            normals: None,
            colors: None,
        }
    }

    /// A cloud of bare float64 points (kept exactly in `points_f64`, rounded into `points`).
    #[must_use]
    pub fn from_points_f64(points: Vec<Point3d>) -> Self {
        PointCloud {
            points: round_points(&points),
            points_f64: Some(points),
            normals: None,
            colors: None,
        }
    }

    /// Replaces the positions with float32 ones and drops `points_f64`.
    pub fn set_points(&mut self, points: Vec<Point3>) {
        self.points = points;
        self.points_f64 = None;
    }

    /// Replaces the positions with float64 ones (rounded into `points`).
    pub fn set_points_f64(&mut self, points: Vec<Point3d>) {
        self.points = round_points(&points);
        self.points_f64 = Some(points);
    }

    /// Whether the cloud carries float64 positions (`points_f64`).
    #[must_use]
    pub fn is_f64(&self) -> bool {
        self.points_f64.is_some()
    }

    /// The positions at the best precision the cloud has, for [`crate::Completer`] and
    /// anything else that must not lose digits far from the origin.
    #[must_use]
    pub fn coords(&self) -> Coords<'_> {
        match &self.points_f64 {
            Some(p) => Coords::F64(p),
            None => Coords::F32(&self.points),
        }
    }

    /// A cloud with optional attributes; fails when an attribute's length differs from the
    /// number of points.
    pub fn new(
        points: Vec<Point3>,
        normals: Option<Vec<Point3>>,
        colors: Option<Vec<[u8; 3]>>,
    ) -> Result<Self> {
        let n = points.len();
        if let Some(nr) = &normals {
            if nr.len() != n {
                return Err(Error::invalid(
                    "normals",
                    format!("{} normals for {n} points", nr.len()),
                ));
            }
        }
        if let Some(c) = &colors {
            if c.len() != n {
                return Err(Error::invalid(
                    "colors",
                    format!("{} colours for {n} points", c.len()),
                ));
            }
        }
        Ok(PointCloud {
            points,
            points_f64: None,
            normals,
            colors,
        })
    }

    /// An empty cloud with room for `n` points and, if asked, their normals and colours.
    #[must_use]
    pub fn with_capacity(n: usize, normals: bool, colors: bool) -> Self {
        PointCloud {
            points: Vec::with_capacity(n),
            points_f64: None,
            normals: normals.then(|| Vec::with_capacity(n)),
            colors: colors.then(|| Vec::with_capacity(n)),
        }
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Axis-aligned bounds `(min, max)`, or `None` for an empty cloud.
    #[must_use]
    pub fn bounds(&self) -> Option<(Point3, Point3)> {
        bounds(&self.points)
    }
}

/// The positions of one cloud, borrowed, at the precision it has: float32 or float64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Coords<'a> {
    /// float32 positions `[N, 3]`.
    F32(&'a [Point3]),
    /// float64 positions `[N, 3]`.
    F64(&'a [Point3d]),
}

impl Coords<'_> {
    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            Coords::F32(p) => p.len(),
            Coords::F64(p) => p.len(),
        }
    }

    /// Whether there are no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the positions are float64.
    #[must_use]
    pub fn is_f64(&self) -> bool {
        matches!(self, Coords::F64(_))
    }

    /// The positions widened to float64 (exact for float32 input).
    #[must_use]
    pub fn to_f64(&self) -> Vec<Point3d> {
        match self {
            Coords::F32(p) => p.iter().map(|q| q.map(f64::from)).collect(),
            Coords::F64(p) => p.to_vec(),
        }
    }
}

impl<'a> From<&'a [Point3]> for Coords<'a> {
    fn from(p: &'a [Point3]) -> Self {
        Coords::F32(p)
    }
}

impl<'a> From<&'a [Point3d]> for Coords<'a> {
    fn from(p: &'a [Point3d]) -> Self {
        Coords::F64(p)
    }
}

impl<'a> From<&'a Vec<Point3>> for Coords<'a> {
    fn from(p: &'a Vec<Point3>) -> Self {
        Coords::F32(p)
    }
}

impl<'a> From<&'a Vec<Point3d>> for Coords<'a> {
    fn from(p: &'a Vec<Point3d>) -> Self {
        Coords::F64(p)
    }
}

/// float64 points rounded to float32 (to nearest; beyond float32's range they become
/// infinite, which [`validate`] then reports).
#[must_use]
pub fn round_points(points: &[Point3d]) -> Vec<Point3> {
    points.iter().map(|p| p.map(|c| c as f32)).collect()
}

/// Axis-aligned bounds `(min, max)` of `points`, or `None` when empty.
#[must_use]
pub fn bounds(points: &[Point3]) -> Option<(Point3, Point3)> {
    let first = *points.first()?;
    Some(points.iter().fold((first, first), |(mut lo, mut hi), p| {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
        (lo, hi)
    }))
}

/// Checks that `points` is non-empty and finite; `what` names the input in the error.
pub fn validate(points: &[Point3], what: &str) -> Result<()> {
    if points.is_empty() {
        return Err(Error::EmptyCloud {
            what: what.to_owned(),
        });
    }
    validate_finite(points, what)
}

/// Checks that `points` (float64) is non-empty and finite, and that it stays finite in
/// float32; `what` names the input in the error.
pub fn validate_f64(points: &[Point3d], what: &str) -> Result<()> {
    if points.is_empty() {
        return Err(Error::EmptyCloud {
            what: what.to_owned(),
        });
    }
    match points
        .iter()
        .position(|p| !p.iter().all(|&c| (c as f32).is_finite()))
    {
        Some(index) => Err(Error::NonFinite {
            what: what.to_owned(),
            index,
            value: points[index].map(|c| c as f32),
        }),
        None => Ok(()),
    }
}

/// Checks that every coordinate of `points` is finite.
pub fn validate_finite(points: &[Point3], what: &str) -> Result<()> {
    match points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        Some(index) => Err(Error::NonFinite {
            what: what.to_owned(),
            index,
            value: points[index],
        }),
        None => Ok(()),
    }
}
