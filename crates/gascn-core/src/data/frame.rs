//! The coordinate frame the model works in, and the map between it and the scan's own frame.
//!
//! This is the one normalisation decision the whole project depends on, so it lives in one
//! place and training, evaluation and inference all call it:
//!
//! - [`FrameMode::Partial`] (the default): the frame is computed from the **partial cloud
//!   alone** — its axis-aligned bounding-box centre goes to the origin and half its bounding-box
//!   diagonal becomes 1. A real scan in metres, anywhere in the camera's field of view, is
//!   completed in that frame and the result mapped back with [`Normalization::invert`]. The
//!   ground truth in training is moved with the *partial's* normalisation, so the network learns
//!   to extend the partial in a frame it can compute at test time.
//! - [`FrameMode::Dataset`]: the identity; the files' own frame is kept. This is the PCN
//!   benchmark's convention (ShapeNet models pre-normalised to the unit cube), used to compare
//!   numbers with published tables.
//!
//! Rotation is never normalised: the up axis ([`UpAxis`]) is assumed known (gravity from the
//! robot, or the dataset's convention), and augmentation rotates about it.

use crate::cloud::{bounds, validate, validate_f64, Point3, Point3d};
use crate::error::{Error, Result};

/// How a sample's frame is chosen; see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameMode {
    /// Centre and scale from the partial cloud's bounding box (computable at inference).
    #[default]
    Partial,
    /// Keep the dataset's own frame (PCN-compatible).
    Dataset,
}

impl FrameMode {
    /// Parses `"partial"` or `"dataset"` (case-insensitive).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`frame`) naming the accepted values.
    pub fn parse(name: &str) -> Result<FrameMode> {
        match name.trim().to_ascii_lowercase().as_str() {
            "partial" => Ok(FrameMode::Partial),
            "dataset" | "pcn" => Ok(FrameMode::Dataset),
            _ => Err(Error::invalid(
                "frame",
                format!("unknown frame {name:?}; expected `partial` or `dataset`"),
            )),
        }
    }

    /// The normalisation this mode gives for a partial cloud.
    ///
    /// # Errors
    /// As [`Normalization::from_partial`] for [`FrameMode::Partial`]; never for `Dataset`.
    pub fn normalization(self, partial: &[Point3]) -> Result<Normalization> {
        match self {
            FrameMode::Partial => Normalization::from_partial(partial),
            FrameMode::Dataset => Ok(Normalization::IDENTITY),
        }
    }
}

/// The vertical axis of a dataset or scan (gravity points along its negative).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// `+y` up: ShapeNet and the PCN dataset.
    Y,
    /// `+z` up: gascn's procedural shapes, YCB models, ROS conventions.
    #[default]
    Z,
}

impl UpAxis {
    /// Parses `"y"` or `"z"` (case-insensitive, an optional leading `+`).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`up`) for anything else.
    pub fn parse(name: &str) -> Result<UpAxis> {
        match name
            .trim()
            .trim_start_matches('+')
            .to_ascii_lowercase()
            .as_str()
        {
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            _ => Err(Error::invalid(
                "up",
                format!("unknown up axis {name:?}; expected `y` or `z`"),
            )),
        }
    }

    /// The coordinate index of this axis (1 for y, 2 for z).
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            UpAxis::Y => 1,
            UpAxis::Z => 2,
        }
    }

    /// Rotates `p` by `angle` radians about this axis (right-handed), through the origin.
    #[must_use]
    pub fn rotate(self, p: Point3, angle: f32) -> Point3 {
        let (s, c) = angle.sin_cos();
        match self {
            // About +y: z → x is the positive direction.
            UpAxis::Y => [c * p[0] + s * p[2], p[1], -s * p[0] + c * p[2]],
            UpAxis::Z => [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]],
        }
    }
}

/// A similarity without rotation: `normalized = (p − center) / scale`.
///
/// `center` is in the source units (metres for scans); `scale` is in source units per
/// normalized unit and always positive and finite. Both are float64, and every map computes in
/// float64 before rounding to float32, so a cloud far from the origin (UTM-like coordinates
/// around 1e6 m, where float32 steps by 0.0625) keeps its digits when its positions are float64
/// ([`Normalization::from_partial_f64`], [`Normalization::invert_f64`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalization {
    /// Source-frame point that maps to the origin, `[3]`.
    pub center: Point3d,
    /// Source length that maps to 1.
    pub scale: f64,
}

impl Default for Normalization {
    fn default() -> Self {
        Normalization::IDENTITY
    }
}

impl Normalization {
    /// The identity map.
    pub const IDENTITY: Normalization = Normalization {
        center: [0.0; 3],
        scale: 1.0,
    };

    /// The frame of [`FrameMode::Partial`]: bounding-box centre to the origin, half the
    /// bounding-box diagonal to 1.
    ///
    /// The bounding box (rather than the centroid and a radius) is used because it depends only
    /// on the extreme points, not on how densely the camera sampled each part of the surface, so
    /// two scans of the same side at different resolutions get the same frame.
    ///
    /// # Errors
    /// [`Error::EmptyCloud`] or [`Error::NonFinite`] for unusable input;
    /// [`Error::InvalidArgument`] (`partial`) when all points coincide (no scale exists).
    ///
    /// ```
    /// use gascn_core::data::Normalization;
    ///
    /// let n = Normalization::from_partial(&[[1.0, 2.0, 3.0], [3.0, 2.0, 3.0]]).unwrap();
    /// assert_eq!(n.center, [2.0, 2.0, 3.0]);
    /// assert_eq!(n.apply([3.0, 2.0, 3.0]), [1.0, 0.0, 0.0]);
    /// assert_eq!(n.invert([1.0, 0.0, 0.0]), [3.0, 2.0, 3.0]);
    /// ```
    pub fn from_partial(partial: &[Point3]) -> Result<Normalization> {
        validate(partial, "partial")?;
        let Some((lo, hi)) = bounds(partial) else {
            return Err(Error::EmptyCloud {
                what: "partial".to_owned(),
            });
        };
        Self::from_bounds(lo.map(f64::from), hi.map(f64::from), partial.len())
    }

    /// [`Normalization::from_partial`] of float64 positions, computed in float64 throughout.
    ///
    /// # Errors
    /// As [`Normalization::from_partial`].
    ///
    /// ```
    /// use gascn_core::data::Normalization;
    ///
    /// // 1e6 + 0.1 is not a float32 (the nearest is 1e6 + 0.125); in float64 it is kept.
    /// let n = Normalization::from_partial_f64(&[[1e6, 0.0, 0.0], [1e6 + 0.2, 0.0, 0.0]]).unwrap();
    /// assert_eq!(n.center[0], 1e6 + 0.1);
    /// assert_eq!(n.invert_f64(n.apply_f64([1e6 + 0.2, 0.0, 0.0]))[0], 1e6 + 0.2);
    /// ```
    pub fn from_partial_f64(partial: &[Point3d]) -> Result<Normalization> {
        validate_f64(partial, "partial")?;
        let first = partial[0];
        let (lo, hi) = partial.iter().fold((first, first), |(mut lo, mut hi), p| {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
            (lo, hi)
        });
        Self::from_bounds(lo, hi, partial.len())
    }

    fn from_bounds(lo: Point3d, hi: Point3d, n: usize) -> Result<Normalization> {
        let center = [0, 1, 2].map(|d| 0.5 * (lo[d] + hi[d]));
        let diag = (0..3).map(|d| (hi[d] - lo[d]).powi(2)).sum::<f64>().sqrt();
        let scale = 0.5 * diag;
        // The scale must also survive float32 (σ and the model's frame are float32).
        if !(scale > f64::from(f32::MIN_POSITIVE) && scale < f64::from(f32::MAX)) {
            return Err(Error::invalid(
                "partial",
                format!("all {n} points coincide; a frame needs a cloud with extent"),
            ));
        }
        Ok(Normalization { center, scale })
    }

    /// Maps a source-frame point into the normalized frame.
    #[must_use]
    pub fn apply(&self, p: Point3) -> Point3 {
        self.apply_f64(p.map(f64::from))
    }

    /// Maps a float64 source-frame point into the normalized frame (computed in float64, then
    /// rounded: the result is near the origin, where float32 is fine).
    #[must_use]
    pub fn apply_f64(&self, p: Point3d) -> Point3 {
        [0, 1, 2].map(|d| ((p[d] - self.center[d]) / self.scale) as f32)
    }

    /// Maps a normalized-frame point back into the source frame.
    #[must_use]
    pub fn invert(&self, p: Point3) -> Point3 {
        self.invert_f64(p).map(|c| c as f32)
    }

    /// Maps a normalized-frame point back into the source frame in float64 (for positions far
    /// from the origin, which float32 would quantise).
    #[must_use]
    pub fn invert_f64(&self, p: Point3) -> Point3d {
        [0, 1, 2].map(|d| f64::from(p[d]) * self.scale + self.center[d])
    }

    /// [`Normalization::apply`] on every point.
    pub fn apply_all(&self, points: &mut [Point3]) {
        for p in points {
            *p = self.apply(*p);
        }
    }

    /// [`Normalization::invert`] on every point.
    pub fn invert_all(&self, points: &mut [Point3]) {
        for p in points {
            *p = self.invert(*p);
        }
    }
}
