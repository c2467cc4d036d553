//! A small point-splat renderer for looking at clouds: partial, coarse, fine and ground truth
//! side by side, as in the paper's figures, written to PNG.
//!
//! Orthographic projection along a view direction given by azimuth and elevation about the up
//! axis, a z-buffer of round splats, and shading from the point's depth (nearer is brighter) or
//! from its normal when the cloud has normals. Panels rendered with the same [`Framing`] share
//! scale and centre, so a partial and its completion line up.
//!
//! Hand-written because what is needed is a few dozen lines of z-buffering on top of the
//! `image` crate's PNG encoder; plotting crates draw 2-D charts, not depth-tested splats.

use std::path::Path;

use crate::cloud::{bounds, Point3};
use crate::data::UpAxis;
use crate::error::{Error, Result};
use crate::io::write_atomic;

/// How points are coloured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Coloring<'a> {
    /// One colour, shaded by depth (or by normal, when given).
    Solid([u8; 3]),
    /// A colour per point (e.g. a scan's RGB), shaded.
    PerPoint(&'a [[u8; 3]]),
    /// A scalar per point mapped through the colour map over `[lo, hi]` (e.g. per-point
    /// distance to the ground truth, the paper's Fig. 7), unshaded so the colour reads true.
    Scalar {
        /// One value per point.
        values: &'a [f32],
        /// Value at the low end of the colour map.
        lo: f32,
        /// Value at the high end (values beyond clamp).
        hi: f32,
    },
}

/// One cloud to draw in a panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer<'a> {
    /// Points, `[N, 3]`, any units.
    pub points: &'a [Point3],
    /// Optional unit normals, `[N, 3]`, for shading.
    pub normals: Option<&'a [Point3]>,
    /// Colouring.
    pub coloring: Coloring<'a>,
}

impl<'a> Layer<'a> {
    /// A layer of one colour.
    #[must_use]
    pub fn solid(points: &'a [Point3], rgb: [u8; 3]) -> Layer<'a> {
        Layer {
            points,
            normals: None,
            coloring: Coloring::Solid(rgb),
        }
    }
}

/// Palette used for the standard panels (partial, coarse, fine, ground truth).
pub mod palette {
    /// Partial input: orange.
    pub const PARTIAL: [u8; 3] = [230, 120, 40];
    /// Coarse output: purple.
    pub const COARSE: [u8; 3] = [140, 90, 200];
    /// Fine output: blue.
    pub const FINE: [u8; 3] = [50, 120, 220];
    /// Ground truth: green.
    pub const TRUTH: [u8; 3] = [60, 160, 90];
}

/// Camera and image settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderConfig {
    /// Panel width in pixels.
    pub width: u32,
    /// Panel height in pixels.
    pub height: u32,
    /// Rotation of the view about the up axis, degrees.
    pub azimuth_deg: f32,
    /// Elevation of the view above the horizontal plane, degrees.
    pub elevation_deg: f32,
    /// The scene's up axis (drawn pointing up in the image).
    pub up: UpAxis,
    /// Splat radius in pixels (0 = one pixel).
    pub point_radius: f32,
    /// Background colour.
    pub background: [u8; 3],
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            width: 480,
            height: 480,
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            up: UpAxis::Z,
            point_radius: 1.5,
            background: [255, 255, 255],
        }
    }
}

/// The world-to-image scale and centre shared by panels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Framing {
    /// World point at the image centre.
    pub center: Point3,
    /// World radius that fits the smaller image side (with a small margin).
    pub radius: f32,
}

impl Framing {
    /// A framing that fits all `clouds` (their joint bounding box).
    ///
    /// # Errors
    /// [`Error::EmptyCloud`] when every cloud is empty.
    pub fn fit<'b>(clouds: impl IntoIterator<Item = &'b [Point3]>) -> Result<Framing> {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for c in clouds {
            if let Some((l, h)) = bounds(c) {
                for d in 0..3 {
                    lo[d] = lo[d].min(l[d]);
                    hi[d] = hi[d].max(h[d]);
                }
            }
        }
        if !lo[0].is_finite() {
            return Err(Error::EmptyCloud {
                what: "render".to_owned(),
            });
        }
        let center = [0, 1, 2].map(|d| 0.5 * (lo[d] + hi[d]));
        let radius = 0.5 * (0..3).map(|d| (hi[d] - lo[d]).powi(2)).sum::<f32>().sqrt();
        Ok(Framing {
            center,
            radius: radius.max(1e-6),
        })
    }
}

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `[H, W, 3]` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// Panels placed left to right (heights must agree).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for no panels or panels of different heights.
    pub fn hstack(panels: &[Image]) -> Result<Image> {
        let Some(first) = panels.first() else {
            return Err(Error::invalid("panels", "nothing to place"));
        };
        let h = first.height;
        if panels.iter().any(|p| p.height != h) {
            return Err(Error::invalid("panels", "panels differ in height"));
        }
        let width: u32 = panels.iter().map(|p| p.width).sum();
        let mut rgb = Vec::with_capacity(width as usize * h as usize * 3);
        for y in 0..h as usize {
            for p in panels {
                let row = p.width as usize * 3;
                rgb.extend_from_slice(&p.rgb[y * row..(y + 1) * row]);
            }
        }
        Ok(Image {
            width,
            height: h,
            rgb,
        })
    }

    /// Panels in a grid of `columns`, row by row; a short last row is padded with `fill`.
    ///
    /// # Errors
    /// As [`Image::hstack`], and [`Error::InvalidArgument`] for `columns == 0` or panels of
    /// different widths.
    pub fn grid(panels: &[Image], columns: usize, fill: [u8; 3]) -> Result<Image> {
        if columns == 0 {
            return Err(Error::invalid("columns", "must be at least 1"));
        }
        let Some(first) = panels.first() else {
            return Err(Error::invalid("panels", "nothing to place"));
        };
        if panels.iter().any(|p| p.width != first.width) {
            return Err(Error::invalid("panels", "panels differ in width"));
        }
        let blank = Image {
            width: first.width,
            height: first.height,
            rgb: fill.repeat(first.width as usize * first.height as usize),
        };
        let mut rows = Vec::new();
        for chunk in panels.chunks(columns) {
            let mut row: Vec<Image> = chunk.to_vec();
            while panels.len() > columns && row.len() < columns {
                row.push(blank.clone());
            }
            rows.push(Image::hstack(&row)?);
        }
        let width = rows[0].width;
        let height = rows.iter().map(|r| r.height).sum();
        let rgb = rows.into_iter().flat_map(|r| r.rgb).collect();
        Ok(Image { width, height, rgb })
    }

    /// Writes the image as an 8-bit RGB PNG, atomically.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be written.
    pub fn write_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        write_atomic(path, |w| {
            image::write_buffer_with_format(
                w,
                &self.rgb,
                self.width,
                self.height,
                image::ExtendedColorType::Rgb8,
                image::ImageFormat::Png,
            )
            .map_err(|e| Error::io(path, std::io::Error::other(e)))
        })
    }
}

/// The view basis: image right, image up, and the direction from the scene towards the viewer.
fn basis(config: &RenderConfig) -> [[f32; 3]; 3] {
    let (az, el) = (
        config.azimuth_deg.to_radians(),
        config.elevation_deg.to_radians(),
    );
    // Work in a z-up frame, then permute for y-up scenes.
    let toward = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let right = [-az.sin(), az.cos(), 0.0];
    let up = [-el.sin() * az.cos(), -el.sin() * az.sin(), el.cos()];
    let to_scene = |v: [f32; 3]| match config.up {
        UpAxis::Z => v,
        // z-up (x, y, z) → y-up (y, z, x) keeps the frame right-handed.
        UpAxis::Y => [v[1], v[2], v[0]],
    };
    [to_scene(right), to_scene(up), to_scene(toward)]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A perceptually ordered colour map (dark blue → teal → yellow), 5 stops, linear between.
#[must_use]
pub fn colormap(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    [0, 1, 2].map(|c| (STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f).round() as u8)
}

/// Renders one panel.
///
/// # Errors
/// [`Error::InvalidArgument`] for a zero-sized image or per-point data whose length differs
/// from the layer's points.
pub fn render(layers: &[Layer<'_>], framing: &Framing, config: &RenderConfig) -> Result<Image> {
    let (w, h) = (config.width as usize, config.height as usize);
    if w == 0 || h == 0 {
        return Err(Error::invalid(
            "size",
            "image width and height must be positive",
        ));
    }
    for l in layers {
        let n = l.points.len();
        let bad = l.normals.is_some_and(|v| v.len() != n)
            || matches!(l.coloring, Coloring::PerPoint(c) if c.len() != n)
            || matches!(l.coloring, Coloring::Scalar { values, .. } if values.len() != n);
        if bad {
            return Err(Error::invalid(
                "layer",
                format!("per-point data of a layer does not match its {n} points"),
            ));
        }
    }
    let [right, up, toward] = basis(config);
    let px_per_unit = 0.5 * (w.min(h) as f32) / (framing.radius * 1.05);
    let mut depth = vec![f32::NEG_INFINITY; w * h];
    let mut rgb = vec![0u8; w * h * 3];
    for px in rgb.chunks_exact_mut(3) {
        px.copy_from_slice(&config.background);
    }
    let r = config.point_radius.max(0.0);
    let ri = r.ceil() as i64;
    for l in layers {
        for (i, p) in l.points.iter().enumerate() {
            let q = [0, 1, 2].map(|d| p[d] - framing.center[d]);
            // Toward-viewer depth, normalised to [-1, 1] over the framing sphere.
            let z = dot(q, toward) / framing.radius;
            let cx = 0.5 * w as f32 + dot(q, right) * px_per_unit;
            let cy = 0.5 * h as f32 - dot(q, up) * px_per_unit;
            let color = shade(l, i, z, toward);
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    if ((dx * dx + dy * dy) as f32) > r * r + 0.5 {
                        continue;
                    }
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                        continue;
                    }
                    let k = y as usize * w + x as usize;
                    if z > depth[k] {
                        depth[k] = z;
                        rgb[3 * k..3 * k + 3].copy_from_slice(&color);
                    }
                }
            }
        }
    }
    Ok(Image {
        width: config.width,
        height: config.height,
        rgb,
    })
}

fn shade(layer: &Layer<'_>, i: usize, z: f32, toward: [f32; 3]) -> [u8; 3] {
    let base = match layer.coloring {
        Coloring::Solid(c) => c,
        Coloring::PerPoint(c) => c[i],
        Coloring::Scalar { values, lo, hi } => {
            let t = (values[i] - lo) / (hi - lo).max(f32::MIN_POSITIVE);
            return colormap(t);
        }
    };
    // Depth cue: far points at 55 % brightness, near at 100 %.
    let mut k = 0.775 + 0.225 * z.clamp(-1.0, 1.0);
    if let Some(n) = layer.normals {
        // Headlight shading, two-sided (normals of scans may point either way).
        k *= 0.35 + 0.65 * dot(n[i], toward).abs();
    }
    base.map(|c| (f32::from(c) * k).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_points_where_expected_and_nearer_wins() {
        let config = RenderConfig {
            width: 64,
            height: 64,
            azimuth_deg: 0.0,
            elevation_deg: 0.0,
            point_radius: 0.0,
            ..RenderConfig::default()
        };
        // Viewer looks from +x: image right is +y, image up is +z.
        let far = [[-1.0, 0.0, 0.0]];
        let near = [[1.0, 0.0, 0.0]];
        let corner = [[0.0, 0.5, 0.5]];
        let framing = Framing {
            center: [0.0; 3],
            radius: 1.0,
        };
        let img = render(
            &[
                Layer::solid(&far, [0, 0, 255]),
                Layer::solid(&near, [255, 0, 0]),
                Layer::solid(&corner, [0, 255, 0]),
            ],
            &framing,
            &config,
        )
        .unwrap();
        let px = |x: usize, y: usize| &img.rgb[3 * (y * 64 + x)..3 * (y * 64 + x) + 3];
        assert_eq!(
            px(32, 32),
            &[255, 0, 0][..],
            "the near point hides the far one"
        );
        // +y → right, +z → up: (0.5, 0.5) lands right of and above the centre.
        let off = 0.5 * 32.0 / 1.05;
        let g = px((32.0 + off) as usize, (32.0 - off) as usize);
        assert!(g[1] > 100 && g[0] < 50, "{g:?}");
        assert_eq!(px(2, 2), &[255, 255, 255][..]);
    }

    #[test]
    fn framing_png_and_errors() {
        let pts: Vec<Point3> = (0..100).map(|i| [i as f32 * 0.01, 0.0, 0.5]).collect();
        let f = Framing::fit([&pts[..]]).unwrap();
        assert!((f.center[0] - 0.495).abs() < 1e-5 && (f.radius - 0.495).abs() < 1e-5);
        assert!(Framing::fit([&[][..]]).is_err());
        let vals: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let layer = Layer {
            points: &pts,
            normals: None,
            coloring: Coloring::Scalar {
                values: &vals,
                lo: 0.0,
                hi: 99.0,
            },
        };
        let config = RenderConfig {
            width: 40,
            height: 30,
            ..RenderConfig::default()
        };
        let img = render(&[layer], &f, &config).unwrap();
        let both = Image::hstack(&[img.clone(), img]).unwrap();
        assert_eq!(
            (both.width, both.height, both.rgb.len()),
            (80, 30, 80 * 30 * 3)
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.png");
        both.write_png(&path).unwrap();
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!(back.as_raw(), &both.rgb);
        let bad = Layer {
            points: &pts,
            normals: Some(&pts[..3]),
            coloring: Coloring::Solid([0; 3]),
        };
        assert!(render(&[bad], &f, &config).is_err());
        assert_eq!(colormap(0.0), [68, 1, 84]);
        assert_eq!(colormap(1.0), [253, 231, 37]);
        assert_eq!(colormap(f32::NAN), [253, 231, 37]);
    }
}
