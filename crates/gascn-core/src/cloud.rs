//! The point-cloud value type shared by I/O, metrics and the model, and input validation.

use crate::error::{Error, Result};

/// One 3D point or vector, `[x, y, z]` (metres for scans, normalized units inside the model).
pub type Point3 = [f32; 3];

/// A point cloud with optional per-point attributes.
///
/// `normals` and `colors`, when present, have exactly `points.len()` entries; readers and
/// [`PointCloud::new`] guarantee it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// Point positions, `[N, 3]`.
    pub points: Vec<Point3>,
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
            normals: None,
            colors: None,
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
            normals,
            colors,
        })
    }

    /// An empty cloud with room for `n` points and, if asked, their normals and colours.
    #[must_use]
    pub fn with_capacity(n: usize, normals: bool, colors: bool) -> Self {
        PointCloud {
            points: Vec::with_capacity(n),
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
