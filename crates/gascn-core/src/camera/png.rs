//! 16-bit depth PNGs (as YCB, TUM and most RGB-D drivers write them) and validity masks.

use std::path::Path;

use image::codecs::png::PngEncoder;
use image::{DynamicImage, ImageBuffer, ImageError, ImageReader, Luma};

use super::{depth_to_points, DepthImage, Intrinsics};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::io::write_atomic;

/// The raw-units-per-metre scale most RGB-D datasets use: depth stored in millimetres.
pub const DEFAULT_DEPTH_SCALE: f64 = 1000.0;

/// A 16-bit depth PNG as stored: raw sensor units (divide by the depth scale for metres),
/// `0` = no measurement, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthPng {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Raw depth per pixel, row-major.
    pub data: Vec<u16>,
}

/// A validity mask read from a PNG: `true` where any channel of the pixel is nonzero.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Validity per pixel, row-major.
    pub valid: Vec<bool>,
}

/// Decodes the image at `path`, mapping failures to typed errors naming the file.
fn decode(path: &Path) -> Result<DynamicImage> {
    let reader = ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    reader.decode().map_err(|e| match e {
        ImageError::IoError(source) => Error::io(path, source),
        other => Error::format(path, "PNG", other.to_string()),
    })
}

/// Reads a 16-bit single-channel (grayscale) depth PNG.
///
/// A missing or unreadable file is [`Error::Io`]; a file that is not a decodable image is
/// [`Error::Format`]; an 8-bit or colour image is [`Error::Unsupported`] (an 8-bit PNG cannot
/// hold depth at useful range and resolution, and a colour PNG is usually the RGB frame given
/// by mistake).
pub fn read_depth_png(path: impl AsRef<Path>) -> Result<DepthPng> {
    let path = path.as_ref();
    match decode(path)? {
        DynamicImage::ImageLuma16(buf) => Ok(DepthPng {
            width: buf.width(),
            height: buf.height(),
            data: buf.into_raw(),
        }),
        other => Err(Error::Unsupported {
            path: path.to_owned(),
            what: format!(
                "a depth image must be a 16-bit grayscale PNG, this one is {:?}",
                other.color()
            ),
        }),
    }
}

/// Reads a mask PNG of any bit depth or colour type; a pixel is valid when any of its channels
/// (alpha excluded) is nonzero. Missing file → [`Error::Io`], undecodable → [`Error::Format`].
pub fn read_mask_png(path: impl AsRef<Path>) -> Result<Mask> {
    let path = path.as_ref();
    let rgb = decode(path)?.into_rgb16();
    let (width, height) = rgb.dimensions();
    let valid = rgb.pixels().map(|p| p.0.iter().any(|&c| c != 0)).collect();
    Ok(Mask {
        width,
        height,
        valid,
    })
}

/// Checks a raw-units-per-metre scale.
fn validate_scale(depth_scale: f64) -> Result<()> {
    if depth_scale.is_finite() && depth_scale > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            "depth_scale",
            format!("{depth_scale} must be positive and finite (raw units per metre)"),
        ))
    }
}

/// Reads a 16-bit depth PNG (and optionally a mask PNG of the same size) and back-projects it
/// into a camera-frame cloud (metres, OpenCV frame).
///
/// `depth_scale` is raw units per metre ([`DEFAULT_DEPTH_SCALE`] = 1000 for millimetres); raw
/// `0` is invalid. Fails on the errors of [`read_depth_png`] and [`read_mask_png`], when the
/// mask's or the intrinsics' size differs from the depth image's, or on a bad scale.
pub fn depth_png_to_cloud(
    depth_path: impl AsRef<Path>,
    intrinsics: &Intrinsics,
    depth_scale: f64,
    mask_path: Option<&Path>,
) -> Result<PointCloud> {
    validate_scale(depth_scale)?;
    let depth_path = depth_path.as_ref();
    let png = read_depth_png(depth_path)?;
    if (png.width, png.height) != (intrinsics.width, intrinsics.height) {
        return Err(Error::invalid(
            "intrinsics",
            format!(
                "{} is {}x{} but the intrinsics are for {}x{}",
                depth_path.display(),
                png.width,
                png.height,
                intrinsics.width,
                intrinsics.height
            ),
        ));
    }
    let mask = match mask_path {
        Some(mp) => Some(read_matching_mask(mp, depth_path, &png)?),
        None => None,
    };
    let metres: Vec<f32> = png
        .data
        .iter()
        .map(|&raw| (f64::from(raw) / depth_scale) as f32)
        .collect();
    let points = depth_to_points(
        &metres,
        png.width,
        png.height,
        intrinsics,
        mask.as_ref().map(|m| m.valid.as_slice()),
    )?;
    Ok(PointCloud::from_points(points))
}

/// Reads the mask at `mask_path` and checks it has the depth image's size.
fn read_matching_mask(mask_path: &Path, depth_path: &Path, png: &DepthPng) -> Result<Mask> {
    let mask = read_mask_png(mask_path)?;
    if (mask.width, mask.height) != (png.width, png.height) {
        return Err(Error::invalid(
            "mask_path",
            format!(
                "{} is {}x{} but the depth image {} is {}x{}",
                mask_path.display(),
                mask.width,
                mask.height,
                depth_path.display(),
                png.width,
                png.height
            ),
        ));
    }
    Ok(mask)
}

/// Writes `image` as a 16-bit grayscale PNG with `raw = round(z · depth_scale)` (pixels
/// without a return are written as 0).
///
/// The write is atomic: the PNG goes to a temporary file in the same directory which is then
/// renamed over `path`, so readers never see a half-written file. Fails when a depth does not
/// fit in 16 bits at this scale (e.g. beyond 65.535 m at 1000/m), on a bad scale, or on I/O.
pub fn write_depth_png(path: impl AsRef<Path>, image: &DepthImage, depth_scale: f64) -> Result<()> {
    validate_scale(depth_scale)?;
    let path = path.as_ref();
    let raw = quantise_to_u16(image, depth_scale)?;
    let buffer: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(image.width, image.height, raw).ok_or_else(|| {
            Error::invalid(
                "image",
                format!(
                    "{} depths for a {}x{} image",
                    image.depth.len(),
                    image.width,
                    image.height
                ),
            )
        })?;
    write_atomic(path, |w| {
        buffer
            .write_with_encoder(PngEncoder::new(w))
            .map_err(|e| match e {
                ImageError::IoError(source) => Error::io(path, source),
                other => Error::format(path, "PNG", other.to_string()),
            })
    })
}

/// Raw 16-bit values for the depths of `image`.
fn quantise_to_u16(image: &DepthImage, depth_scale: f64) -> Result<Vec<u16>> {
    image
        .depth
        .iter()
        .map(|&z| {
            if !super::depth_image::is_valid_depth(z) {
                return Ok(0);
            }
            let raw = (f64::from(z) * depth_scale).round();
            if raw > f64::from(u16::MAX) {
                return Err(Error::invalid(
                    "depth_scale",
                    format!("depth {z} m × {depth_scale}/m does not fit in 16 bits"),
                ));
            }
            Ok(raw as u16)
        })
        .collect()
}
