//! Pinhole intrinsics and the pixel convention shared by the renderer and back-projection.

use crate::error::{Error, Result};

/// Pinhole camera intrinsics, in pixels.
///
/// Frame and pixel conventions (OpenCV's, which PCN's back-projection also uses):
///
/// - camera frame: x right, y down, z forward along the optical axis, metres;
/// - a point `(x, y, z)` with `z > 0` projects to the continuous image coordinate
///   `(fx·x/z + cx, fy·y/z + cy)`;
/// - the pixel with integer index `(u, v)` (column `u`, row `v`) is centred on the image
///   coordinate `(u, v)` and covers `[u − ½, u + ½) × [v − ½, v + ½)`; the renderer samples
///   exactly there, and back-projection inverts exactly that: `x = (u − cx)·z/fx`;
/// - depth is `z`, the distance along the optical axis, not the length of the ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width in pixels (number of columns).
    pub width: u32,
    /// Image height in pixels (number of rows).
    pub height: u32,
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point, column coordinate in pixels.
    pub cx: f64,
    /// Principal point, row coordinate in pixels.
    pub cy: f64,
}

impl Default for Intrinsics {
    /// PCN's render settings: 160 × 120 pixels, focal length 100 px, principal point (80, 60).
    fn default() -> Self {
        Intrinsics {
            width: 160,
            height: 120,
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
        }
    }
}

impl Intrinsics {
    /// Validated intrinsics: sizes must be positive, focal lengths positive and finite, the
    /// principal point finite (it may lie outside the image, as for cropped sensors).
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self> {
        let k = Intrinsics {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        };
        k.validate()?;
        Ok(k)
    }

    /// Intrinsics with one focal length `f` and the principal point at the image centre
    /// `(width / 2, height / 2)` — how PCN builds its matrix.
    pub fn centered(width: u32, height: u32, f: f64) -> Result<Self> {
        Self::new(
            width,
            height,
            f,
            f,
            f64::from(width) / 2.0,
            f64::from(height) / 2.0,
        )
    }

    /// Checks the invariants [`Intrinsics::new`] enforces (for values built as struct literals).
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid(
                "intrinsics",
                format!("image size {}x{} must be positive", self.width, self.height),
            ));
        }
        for (name, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::invalid(
                    "intrinsics",
                    format!("focal length {name} = {f} must be positive and finite"),
                ));
            }
        }
        for (name, c) in [("cx", self.cx), ("cy", self.cy)] {
            if !c.is_finite() {
                return Err(Error::invalid(
                    "intrinsics",
                    format!("principal point {name} = {c} must be finite"),
                ));
            }
        }
        Ok(())
    }

    /// Number of pixels, `width · height`.
    #[must_use]
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Projects a camera-frame point (metres, `z > 0`) to its continuous image coordinate
    /// `(column, row)` in pixels.
    #[must_use]
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        [
            self.fx * p[0] / p[2] + self.cx,
            self.fy * p[1] / p[2] + self.cy,
        ]
    }

    /// The camera-frame point at depth `z` (metres along the optical axis) seen at image
    /// coordinate `(u, v)` (pixels): the inverse of [`Intrinsics::project`].
    #[must_use]
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        [(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z]
    }

    /// The half-angle (radians) of the narrower field of view: the largest cone around the
    /// optical axis that stays inside the image on every side, measured from the principal
    /// point to the nearest image border (the outer half of the edge pixels included).
    #[must_use]
    pub fn min_half_fov(&self) -> f64 {
        let left = self.cx + 0.5;
        let right = f64::from(self.width) - 0.5 - self.cx;
        let top = self.cy + 0.5;
        let bottom = f64::from(self.height) - 0.5 - self.cy;
        let horizontal = left.min(right) / self.fx;
        let vertical = top.min(bottom) / self.fy;
        horizontal.min(vertical).max(0.0).atan()
    }
}
