//! The rendered depth image and back-projection of depth pixels to 3D points.

use nalgebra::Point3 as NPoint3;

use super::{Intrinsics, Pose};
use crate::cloud::{Point3, PointCloud};
use crate::error::{Error, Result};

/// A depth image as the virtual camera renders it, row-major (`index = v · width + u`).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Depth per pixel, metres along the optical axis (camera-frame `z`); `0.0` = no return.
    pub depth: Vec<f32>,
    /// Index of the mesh triangle seen at each pixel, [`DepthImage::NO_TRIANGLE`] where there is
    /// no return; lets the sensor model look up each pixel's surface normal.
    pub triangle: Vec<u32>,
}

impl DepthImage {
    /// The triangle index of a pixel without a return.
    pub const NO_TRIANGLE: u32 = u32::MAX;

    /// An image of `width × height` pixels with no returns.
    #[must_use]
    pub fn empty(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        DepthImage {
            width,
            height,
            depth: vec![0.0; n],
            triangle: vec![Self::NO_TRIANGLE; n],
        }
    }

    /// The row-major index of pixel `(u, v)` (column, row).
    #[must_use]
    pub fn index(&self, u: u32, v: u32) -> usize {
        v as usize * self.width as usize + u as usize
    }

    /// Depth of pixel `(u, v)` in metres, `None` without a return or outside the image.
    #[must_use]
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let z = self.depth[self.index(u, v)];
        is_valid_depth(z).then_some(z)
    }

    /// Number of pixels with a return.
    #[must_use]
    pub fn valid_count(&self) -> usize {
        self.depth.iter().filter(|z| is_valid_depth(**z)).count()
    }

    /// Removes the return of the pixel at row-major index `i` (the sensor model's dropout).
    pub fn clear_pixel(&mut self, i: usize) {
        self.depth[i] = 0.0;
        self.triangle[i] = Self::NO_TRIANGLE;
    }
}

/// A depth is a return when it is positive and finite (0 = none, as sensors write it).
pub(crate) fn is_valid_depth(z: f32) -> bool {
    z > 0.0 && z.is_finite()
}

/// The camera-frame points (metres) of the valid pixels of a row-major depth image, in pixel
/// order, with the pixel's `(u, v)`.
fn camera_points<'a>(
    depth: &'a [f32],
    width: u32,
    intrinsics: &'a Intrinsics,
    mask: Option<&'a [bool]>,
) -> impl Iterator<Item = [f64; 3]> + 'a {
    let w = width.max(1) as usize;
    depth.iter().enumerate().filter_map(move |(i, &z)| {
        let masked_in = mask.is_none_or(|m| m[i]);
        if !(masked_in && is_valid_depth(z)) {
            return None;
        }
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        Some(intrinsics.unproject(u, v, f64::from(z)))
    })
}

/// Back-projects the returns of `image` into the object frame: each valid pixel `(u, v)` with
/// depth `z` becomes the camera-frame point `((u − cx)·z/fx, (v − cy)·z/fy, z)`, mapped through
/// `pose`. Points come in row-major pixel order; the cloud has no normals or colours.
///
/// Only the focal lengths and principal point of `intrinsics` are used; the image's own size
/// defines the pixel grid.
#[must_use]
pub fn back_project(image: &DepthImage, intrinsics: &Intrinsics, pose: &Pose) -> PointCloud {
    let iso = pose.camera_to_object;
    let points = camera_points(&image.depth, image.width, intrinsics, None)
        .map(|p| {
            let q = iso * NPoint3::from(p);
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    PointCloud::from_points(points)
}

/// Back-projects a row-major depth image (metres, `0`/negative/non-finite = invalid) into
/// camera-frame points (metres, OpenCV frame), keeping only pixels where `mask` (if given) is
/// `true`.
///
/// Fails when `depth` or `mask` does not hold `width · height` values, when `width × height`
/// differs from the intrinsics' image size, or when the intrinsics are invalid.
pub fn depth_to_points(
    depth: &[f32],
    width: u32,
    height: u32,
    intrinsics: &Intrinsics,
    mask: Option<&[bool]>,
) -> Result<Vec<Point3>> {
    intrinsics.validate()?;
    if (width, height) != (intrinsics.width, intrinsics.height) {
        return Err(Error::invalid(
            "width/height",
            format!(
                "the depth image is {width}x{height} but the intrinsics are for {}x{}",
                intrinsics.width, intrinsics.height
            ),
        ));
    }
    let n = width as usize * height as usize;
    if depth.len() != n {
        return Err(Error::invalid(
            "depth",
            format!("{} values for a {width}x{height} image", depth.len()),
        ));
    }
    if let Some(m) = mask {
        if m.len() != n {
            return Err(Error::invalid(
                "mask",
                format!("{} values for a {width}x{height} image", m.len()),
            ));
        }
    }
    Ok(camera_points(depth, width, intrinsics, mask)
        .map(|p| p.map(|c| c as f32))
        .collect())
}
