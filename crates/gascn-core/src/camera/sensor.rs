//! A depth-sensor model: the imperfections of a real RGB-D camera applied to a clean render.

use std::str::FromStr;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::depth_image::is_valid_depth;
use super::{DepthImage, Intrinsics, Pose};
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// Width (degrees) of the soft ramp below [`SensorModel::grazing_angle_deg`]: over it the
/// probability of losing a pixel rises linearly from 0 to 1, as real sensors fade out
/// gradually on slanted surfaces rather than at a hard cut-off.
pub const GRAZING_RAMP_DEG: f64 = 10.0;

/// How a simulated depth sensor degrades a clean render. All effects are independent and
/// off at zero (see [`NoisePreset::Off`]).
///
/// Applied by [`SensorModel::apply`] in this order, all decided from the clean render:
/// grazing-angle loss, edge dropout, random dropout, axial Gaussian noise, quantisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Axial noise coefficient, 1/metre: each depth gets Gaussian noise with standard
    /// deviation `σ = depth_noise · z²` metres (structured-light and stereo sensors' error
    /// grows with the square of the distance).
    pub depth_noise: f64,
    /// Probability in [0, 1] that any pixel loses its return (speckle, IR interference).
    pub dropout: f64,
    /// Probability in [0, 1] that a pixel next to a depth discontinuity loses its return
    /// (the "flying pixel" and occlusion-shadow losses at silhouettes).
    pub edge_dropout: f64,
    /// A pixel is next to a discontinuity when a 4-neighbour has no return or differs in depth
    /// by more than `edge_threshold · z` (relative, so the test works at any range: a slanted
    /// surface at 75° changes by only `tan 75° / f ≈ 0.04 · z` per pixel at f = 100 px).
    pub edge_threshold: f64,
    /// Pixels whose surface normal is more than this many degrees from the view ray are
    /// dropped (with a [`GRAZING_RAMP_DEG`] ramp below it); `≥ 90` turns the test off.
    pub grazing_angle_deg: f64,
    /// Depth step in metres (the sensor's output resolution); `0` = no quantisation.
    pub quantisation: f64,
}

/// Named sensor models.
///
/// | preset | `depth_noise` | `dropout` | `edge_dropout` | `grazing_angle_deg` | `quantisation` |
/// |---|---|---|---|---|---|
/// | `Off` | 0 | 0 | 0 | 90 (off) | 0 |
/// | `Light` | 5e-4 (σ = 0.5 mm at 1 m) | 0.005 | 0.25 | 85 | 0 |
/// | `Realistic` | 1.5e-3 (σ = 1.5 mm at 1 m, 6 mm at 2 m) | 0.02 | 0.5 | 75 | 1 mm |
///
/// `Realistic` follows published Kinect / RealSense-class figures: axial noise growing as z²
/// with σ ≈ 1.5 mm at 1 m (Khoshelham & Elberink 2012 report ≈ 4 cm at 5 m for Kinect v1;
/// Nguyen, Izadi & Lovell 2012 fit σ_z ≈ 1.2 mm + 1.9 mm·(z − 0.4)²), missing returns on
/// surfaces steeper than about 70–80° and along silhouettes, and the 1 mm step of a 16-bit
/// millimetre depth PNG. `Light` is a mild version for ablations. `edge_threshold` is 0.05
/// in all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoisePreset {
    /// The exact render: nothing is changed.
    #[default]
    Off,
    /// Mild noise and few losses.
    Light,
    /// Kinect / RealSense-like noise and losses.
    Realistic,
}

impl FromStr for NoisePreset {
    type Err = Error;

    /// Parses `"off"`, `"light"` or `"realistic"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "off" => Ok(NoisePreset::Off),
            "light" => Ok(NoisePreset::Light),
            "realistic" => Ok(NoisePreset::Realistic),
            _ => Err(Error::invalid(
                "noise preset",
                format!("{s:?}: expected one of off, light, realistic"),
            )),
        }
    }
}

impl NoisePreset {
    /// Same as [`str::parse`]: `"off"`, `"light"` or `"realistic"`.
    pub fn parse(s: &str) -> Result<Self> {
        s.parse()
    }
}

impl Default for SensorModel {
    /// [`NoisePreset::Off`]: the exact render.
    fn default() -> Self {
        SensorModel::preset(NoisePreset::Off)
    }
}

/// The random numbers one pixel consumes, always drawn in full so that every pixel's fate
/// depends only on the seed and its index, never on which other effects are enabled.
struct PixelDraws {
    grazing: f64,
    edge: f64,
    dropout: f64,
    gaussian: f64,
}

impl PixelDraws {
    fn draw(rng: &mut ChaCha8Rng) -> Self {
        PixelDraws {
            grazing: rng.random(),
            edge: rng.random(),
            dropout: rng.random(),
            gaussian: rng.sample(StandardNormal),
        }
    }
}

impl SensorModel {
    /// The parameters of a named preset (see [`NoisePreset`] for the numbers).
    #[must_use]
    pub fn preset(preset: NoisePreset) -> Self {
        match preset {
            NoisePreset::Off => SensorModel {
                depth_noise: 0.0,
                dropout: 0.0,
                edge_dropout: 0.0,
                edge_threshold: 0.05,
                grazing_angle_deg: 90.0,
                quantisation: 0.0,
            },
            NoisePreset::Light => SensorModel {
                depth_noise: 5e-4,
                dropout: 0.005,
                edge_dropout: 0.25,
                edge_threshold: 0.05,
                grazing_angle_deg: 85.0,
                quantisation: 0.0,
            },
            NoisePreset::Realistic => SensorModel {
                depth_noise: 1.5e-3,
                dropout: 0.02,
                edge_dropout: 0.5,
                edge_threshold: 0.05,
                grazing_angle_deg: 75.0,
                quantisation: 1e-3,
            },
        }
    }

    /// Checks every parameter's range: non-negative finite noise, quantisation and threshold,
    /// probabilities in [0, 1], grazing angle in (0, 180].
    pub fn validate(&self) -> Result<()> {
        let non_negative = [
            ("depth_noise", self.depth_noise),
            ("edge_threshold", self.edge_threshold),
            ("quantisation", self.quantisation),
        ];
        for (name, x) in non_negative {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Error::invalid(name, format!("{x} must be finite and ≥ 0")));
            }
        }
        for (name, p) in [
            ("dropout", self.dropout),
            ("edge_dropout", self.edge_dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::invalid(name, format!("{p} is not a probability")));
            }
        }
        let g = self.grazing_angle_deg;
        if !(g > 0.0 && g <= 180.0) {
            return Err(Error::invalid(
                "grazing_angle_deg",
                format!("{g} must be in (0, 180] degrees"),
            ));
        }
        Ok(())
    }

    /// Whether the model leaves every render unchanged.
    #[must_use]
    pub fn is_off(&self) -> bool {
        self.depth_noise == 0.0
            && self.dropout == 0.0
            && self.edge_dropout == 0.0
            && self.grazing_angle_deg >= 90.0
            && self.quantisation == 0.0
    }

    /// Degrades `image`, rendered from `mesh` with `intrinsics` at `pose`, in place.
    ///
    /// Deterministic for a seed (ChaCha8, one fixed set of draws per pixel in row-major
    /// order). Dropped pixels get depth 0 and [`DepthImage::NO_TRIANGLE`]; a pixel whose noisy
    /// depth falls to ≤ 0 is dropped too. The pose is needed to turn face normals into the
    /// camera frame for the grazing-angle test. Fails on invalid parameters, when the image
    /// size or its buffers' lengths differ from the intrinsics', or when a pixel names a
    /// triangle `mesh` lacks.
    pub fn apply(
        &self,
        image: &mut DepthImage,
        mesh: &TriMesh,
        intrinsics: &Intrinsics,
        pose: &Pose,
        seed: u64,
    ) -> Result<()> {
        self.validate()?;
        intrinsics.validate()?;
        if (image.width, image.height) != (intrinsics.width, intrinsics.height) {
            return Err(Error::invalid(
                "image",
                format!(
                    "{}x{} image for {}x{} intrinsics",
                    image.width, image.height, intrinsics.width, intrinsics.height
                ),
            ));
        }
        let n = intrinsics.pixel_count();
        if image.depth.len() != n || image.triangle.len() != n {
            return Err(Error::invalid(
                "image",
                format!(
                    "{} depths and {} triangle ids for {n} pixels",
                    image.depth.len(),
                    image.triangle.len()
                ),
            ));
        }
        if self.is_off() {
            return Ok(());
        }
        let edges = discontinuities(image, self.edge_threshold);
        let grazing = self.grazing_loss(image, mesh, intrinsics, pose)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for i in 0..image.depth.len() {
            let draws = PixelDraws::draw(&mut rng);
            if !is_valid_depth(image.depth[i]) {
                continue;
            }
            let lost = draws.grazing < grazing[i]
                || (edges[i] && draws.edge < self.edge_dropout)
                || draws.dropout < self.dropout;
            if lost {
                image.clear_pixel(i);
                continue;
            }
            let z = self.measured_depth(f64::from(image.depth[i]), draws.gaussian);
            if z > 0.0 {
                image.depth[i] = z as f32;
            } else {
                image.clear_pixel(i);
            }
        }
        Ok(())
    }

    /// The true depth `z` plus `σ(z) · gaussian`, quantised to the sensor's step.
    fn measured_depth(&self, z: f64, gaussian: f64) -> f64 {
        let noisy = z + self.depth_noise * z * z * gaussian;
        if self.quantisation > 0.0 {
            (noisy / self.quantisation).round() * self.quantisation
        } else {
            noisy
        }
    }

    /// Per pixel, the probability of losing the return to the grazing-angle test (0 where
    /// there is no return or the test is off).
    fn grazing_loss(
        &self,
        image: &DepthImage,
        mesh: &TriMesh,
        k: &Intrinsics,
        pose: &Pose,
    ) -> Result<Vec<f64>> {
        let mut loss = vec![0.0; image.depth.len()];
        if self.grazing_angle_deg >= 90.0 {
            return Ok(loss);
        }
        let to_camera = pose.camera_to_object.rotation.inverse();
        let full = self.grazing_angle_deg;
        let start = (full - GRAZING_RAMP_DEG).max(0.0);
        let w = image.width as usize;
        for (i, &t) in image.triangle.iter().enumerate() {
            if !is_valid_depth(image.depth[i]) || t == DepthImage::NO_TRIANGLE {
                continue;
            }
            if t as usize >= mesh.len() {
                return Err(Error::invalid(
                    "mesh",
                    format!(
                        "pixel {i} shows triangle {t} but the mesh has {}",
                        mesh.len()
                    ),
                ));
            }
            let n = Vector3::from(mesh.face_normal(t as usize).map(f64::from));
            let n = to_camera * n;
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let ray = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0).normalize();
            // Sign-agnostic: winding may be inconsistent, and either side can face the camera.
            let angle = n.dot(&ray).abs().min(1.0).acos().to_degrees();
            loss[i] = if angle >= full {
                1.0
            } else if angle > start {
                (angle - start) / (full - start)
            } else {
                0.0
            };
        }
        Ok(loss)
    }
}

/// Per pixel, whether it has a return and a 4-neighbour inside the image either has none or
/// differs in depth by more than `threshold · z`.
fn discontinuities(image: &DepthImage, threshold: f64) -> Vec<bool> {
    let (w, h) = (image.width as usize, image.height as usize);
    let mut out = vec![false; w * h];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = image.depth[i];
            if !is_valid_depth(z) {
                continue;
            }
            let limit = threshold * f64::from(z);
            let mut neighbours = [None; 4];
            if u > 0 {
                neighbours[0] = Some(i - 1);
            }
            if u + 1 < w {
                neighbours[1] = Some(i + 1);
            }
            if v > 0 {
                neighbours[2] = Some(i - w);
            }
            if v + 1 < h {
                neighbours[3] = Some(i + w);
            }
            out[i] = neighbours.iter().flatten().any(|&j| {
                let zj = image.depth[j];
                !is_valid_depth(zj) || f64::from((zj - z).abs()) > limit
            });
        }
    }
    out
}

impl NoisePreset {
    /// The preset's name as [`NoisePreset::parse`] takes it: `off`, `light`, `realistic`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            NoisePreset::Off => "off",
            NoisePreset::Light => "light",
            NoisePreset::Realistic => "realistic",
        }
    }
}

impl std::fmt::Display for NoisePreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
