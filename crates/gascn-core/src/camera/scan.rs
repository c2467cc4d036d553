//! PCN's partial-scan protocol: several random views of an object, back-projected.

use rayon::prelude::*;

use super::{
    auto_distance, back_project, render_depth, sample_poses, Intrinsics, Pose, Viewpoints,
};
use super::{NoisePreset, SensorModel};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// The slack [`scan`] leaves around the bounding sphere when it picks the distance itself.
pub const AUTO_DISTANCE_MARGIN: f64 = 1.1;

/// The bounding-box diagonals, metres, of the objects a depth camera plausibly scans (a 5 mm
/// screw to a 10 m room). A mesh whose units are not stated ([`MeshUnits::Unstated`]) is taken
/// to be in metres only when its diagonal lies in this range.
pub const PLAUSIBLE_DIAGONAL_M: (f64, f64) = (0.005, 10.0);

/// The length unit of a mesh's coordinates, as the sensor model needs it.
///
/// [`SensorModel`] is defined in metres (σ = 1.5 mm · (z / 1 m)², a 1 mm depth step), so the
/// scan of a mesh in other units must know how long its unit is: the mesh is scaled to metres
/// for the scan and the views (points and camera poses) are scaled back, so they come out in
/// the **mesh's own units**, over the mesh. The unit changes nothing with the sensor off
/// ([`SensorModel::is_off`]); only the noise and the quantisation depend on it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MeshUnits {
    /// Not stated: metres are assumed, and with the sensor on a mesh whose bounding-box
    /// diagonal is outside [`PLAUSIBLE_DIAGONAL_M`] is refused ([`Error::InvalidArgument`]
    /// `units`) rather than scanned with absurd noise.
    #[default]
    Unstated,
    /// Stated: this many metres per mesh unit (1 for m, 0.01 for cm, 0.001 for mm, 0.0254 for
    /// inches); taken as given, whatever the mesh's size.
    MetresPerUnit(f64),
}

impl MeshUnits {
    /// Metres, stated.
    pub const METRES: MeshUnits = MeshUnits::MetresPerUnit(1.0);
    /// Centimetres.
    pub const CENTIMETRES: MeshUnits = MeshUnits::MetresPerUnit(0.01);
    /// Millimetres.
    pub const MILLIMETRES: MeshUnits = MeshUnits::MetresPerUnit(0.001);

    /// Parses `m`, `cm`, `mm` (case-insensitive) or a positive number of metres per unit
    /// (`0.0254` for inches).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`units`) for anything else.
    ///
    /// ```
    /// use gascn_core::camera::MeshUnits;
    ///
    /// assert_eq!(MeshUnits::parse("mm").unwrap(), MeshUnits::MILLIMETRES);
    /// assert_eq!(MeshUnits::parse("0.0254").unwrap(), MeshUnits::MetresPerUnit(0.0254));
    /// assert!(MeshUnits::parse("furlong").is_err() && MeshUnits::parse("-1").is_err());
    /// ```
    pub fn parse(text: &str) -> Result<MeshUnits> {
        let t = text.trim().to_ascii_lowercase();
        let units = match t.as_str() {
            "m" | "metre" | "metres" | "meter" | "meters" => MeshUnits::METRES,
            "cm" => MeshUnits::CENTIMETRES,
            "mm" => MeshUnits::MILLIMETRES,
            _ => match t.parse::<f64>() {
                Ok(f) => MeshUnits::MetresPerUnit(f),
                Err(_) => {
                    return Err(Error::invalid(
                        "units",
                        format!(
                            "{text:?}: expected m, cm, mm or metres per mesh unit (e.g. 0.0254)"
                        ),
                    ))
                }
            },
        };
        units.validate()?;
        Ok(units)
    }

    /// Checks that a stated factor is positive and finite.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`units`).
    pub fn validate(&self) -> Result<()> {
        match *self {
            MeshUnits::MetresPerUnit(f) if !(f.is_finite() && f > 0.0) => Err(Error::invalid(
                "units",
                format!("{f} metres per unit: must be positive and finite"),
            )),
            _ => Ok(()),
        }
    }

    /// Metres per mesh unit (1 when unstated).
    #[must_use]
    pub fn metres_per_unit(&self) -> f64 {
        match *self {
            MeshUnits::Unstated => 1.0,
            MeshUnits::MetresPerUnit(f) => f,
        }
    }

    /// Whether the unit was stated.
    #[must_use]
    pub fn is_stated(&self) -> bool {
        matches!(self, MeshUnits::MetresPerUnit(_))
    }

    /// `m`, `cm`, `mm`, or `F m` for another factor (as [`MeshUnits::parse`] reads it back,
    /// but for the `m`), `m (assumed)` when unstated.
    #[must_use]
    pub fn name(&self) -> String {
        match *self {
            MeshUnits::Unstated => "m (assumed)".to_owned(),
            MeshUnits::MetresPerUnit(1.0) => "m".to_owned(),
            MeshUnits::MetresPerUnit(0.01) => "cm".to_owned(),
            MeshUnits::MetresPerUnit(0.001) => "mm".to_owned(),
            MeshUnits::MetresPerUnit(f) => format!("{f} m"),
        }
    }

    /// Metres per unit of `mesh` for a scan with `sensor`: the stated factor, or 1 for an
    /// unstated unit after the plausibility check (see [`MeshUnits::Unstated`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`units`) for an invalid factor, or an unstated unit with the
    /// sensor on and a bounding-box diagonal outside [`PLAUSIBLE_DIAGONAL_M`].
    pub fn resolve(&self, mesh: &TriMesh, sensor: &SensorModel) -> Result<f64> {
        self.validate()?;
        if self.is_stated() || sensor.is_off() {
            return Ok(self.metres_per_unit());
        }
        let Some((lo, hi)) = mesh.bounds() else {
            return Ok(1.0);
        };
        let diag = (0..3)
            .map(|d| (f64::from(hi[d]) - f64::from(lo[d])).powi(2))
            .sum::<f64>()
            .sqrt();
        let (min, max) = PLAUSIBLE_DIAGONAL_M;
        if diag < min || diag > max {
            return Err(Error::invalid(
                "units",
                format!(
                    "the mesh's bounding-box diagonal is {diag:.4} units, implausible for metres \
                     (a scanned object is {min}–{max} m across), so the sensor noise (defined in \
                     metres) would be wrong; state the mesh's unit (--units / units=: mm, cm, m, \
                     or metres per unit)"
                ),
            ));
        }
        Ok(1.0)
    }
}

/// How to scan one object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanConfig {
    /// Number of views (PCN: 8).
    pub views: usize,
    /// The virtual camera (default: PCN's 160 × 120, f = 100 px).
    pub intrinsics: Intrinsics,
    /// Camera distance from the object-frame origin, in the mesh's units; `None` =
    /// [`auto_distance`] of the mesh's bounding sphere about the origin with
    /// [`AUTO_DISTANCE_MARGIN`].
    pub distance: Option<f64>,
    /// The sensor imperfections applied to each render (default: off).
    pub sensor: SensorModel,
    /// Where the cameras stand (default: anywhere on the sphere, PCN's protocol).
    pub viewpoints: Viewpoints,
    /// Seed of the camera poses and the sensor noise.
    pub seed: u64,
    /// The mesh's length unit (default: unstated, metres assumed and checked; see
    /// [`MeshUnits`]). Views come back in the mesh's units.
    pub units: MeshUnits,
}

impl Default for ScanConfig {
    fn default() -> Self {
        ScanConfig {
            views: 8,
            intrinsics: Intrinsics::default(),
            distance: None,
            sensor: SensorModel::preset(NoisePreset::Off),
            viewpoints: Viewpoints::Sphere,
            seed: 0,
            units: MeshUnits::Unstated,
        }
    }
}

/// One partial scan: where the camera was and what it saw.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The camera pose (camera → object frame; its translation in the mesh's units).
    pub pose: Pose,
    /// The back-projected returns in the object frame, in the mesh's units (no normals or
    /// colours).
    pub cloud: PointCloud,
}

/// Scans `mesh` (object frame, centred near the origin as PCN's normalised models are) from
/// `config.views` random cameras looking at the origin, and back-projects each depth image
/// into the object frame.
///
/// Views are rendered in parallel with rayon; the result is deterministic for a seed and
/// independent of the thread count (each view's sensor noise is seeded from the scan seed
/// and the view index). Clouds hold a variable number of points, and a view can be empty
/// (e.g. a thin object seen edge-on, or heavy dropout): such views are kept, in order, so the
/// caller decides whether to skip or redraw them.
///
/// The sensor model works in metres: a mesh in other units ([`ScanConfig::units`]) is scaled
/// to metres for the scan, and its views scaled back into the mesh's units.
///
/// Fails when `views` is 0, the mesh has no triangles, the distance is not positive and
/// finite, the intrinsics or sensor parameters are invalid, or the units are invalid or
/// unstated for a mesh whose size is implausible in metres ([`MeshUnits::resolve`]).
pub fn scan(mesh: &TriMesh, config: &ScanConfig) -> Result<Vec<View>> {
    config.intrinsics.validate()?;
    config.sensor.validate()?;
    if config.views == 0 {
        return Err(Error::invalid("views", "at least one view is needed"));
    }
    if mesh.is_empty() {
        return Err(Error::invalid("mesh", "the mesh has no triangles"));
    }
    let s = config.units.resolve(mesh, &config.sensor)?;
    if s == 1.0 {
        return scan_metres(mesh, config);
    }
    let to_metres = |c: f32| (f64::from(c) * s) as f32;
    let mut metres = mesh.clone();
    metres.map_vertices(|v| v.map(to_metres));
    let in_metres = ScanConfig {
        distance: config.distance.map(|d| d * s),
        units: MeshUnits::METRES,
        ..*config
    };
    let mut views = scan_metres(&metres, &in_metres)?;
    let to_units = |c: f32| (f64::from(c) / s) as f32;
    for v in &mut views {
        for p in &mut v.cloud.points {
            *p = p.map(to_units);
        }
        let iso = v.pose.camera_to_object;
        v.pose = Pose::new(nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(iso.translation.vector / s),
            iso.rotation,
        ));
    }
    Ok(views)
}

/// [`scan`] of a mesh whose units are metres (checked or stated by the caller).
fn scan_metres(mesh: &TriMesh, config: &ScanConfig) -> Result<Vec<View>> {
    let distance = match config.distance {
        Some(d) => d,
        None => auto_distance(
            bounding_radius(mesh),
            &config.intrinsics,
            AUTO_DISTANCE_MARGIN,
        )?,
    };
    let poses = sample_poses(&config.viewpoints, config.views, distance, config.seed)?;
    poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| scan_view(mesh, config, pose, view_seed(config.seed, i)))
        .collect()
}

/// [`scan`] of a mesh wherever it sits in its frame: the cameras orbit the centre of its
/// bounding box (not the frame's origin), and the clouds and poses come back in the mesh's
/// own frame. This is what a user scanning a mesh file wants (a YCB model's origin is not its
/// centre); [`scan`] is the PCN convention for models already centred.
///
/// # Errors
/// As [`scan`].
pub fn scan_in_place(mesh: &TriMesh, config: &ScanConfig) -> Result<Vec<View>> {
    let Some((lo, hi)) = mesh.bounds() else {
        return Err(Error::invalid("mesh", "the mesh has no vertices"));
    };
    let c = [0, 1, 2].map(|d| 0.5 * (lo[d] + hi[d]));
    let mut centred = mesh.clone();
    centred.map_vertices(|v| [v[0] - c[0], v[1] - c[1], v[2] - c[2]]);
    let mut views = scan(&centred, config)?;
    let shift = nalgebra::Translation3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
    for v in &mut views {
        for p in &mut v.cloud.points {
            *p = [p[0] + c[0], p[1] + c[1], p[2] + c[2]];
        }
        v.pose = Pose::new(shift * v.pose.camera_to_object);
    }
    Ok(views)
}

/// Renders, degrades and back-projects one view.
fn scan_view(mesh: &TriMesh, config: &ScanConfig, pose: &Pose, seed: u64) -> Result<View> {
    let mut image = render_depth(mesh, &config.intrinsics, pose);
    config
        .sensor
        .apply(&mut image, mesh, &config.intrinsics, pose, seed)?;
    Ok(View {
        pose: *pose,
        cloud: back_project(&image, &config.intrinsics, pose),
    })
}

/// Radius of the smallest origin-centred sphere holding every vertex (the cameras orbit the
/// origin, so that is the sphere that must fit the field of view).
#[must_use]
pub fn bounding_radius(mesh: &TriMesh) -> f64 {
    mesh.vertices
        .iter()
        .map(|v| v.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>())
        .fold(0.0, f64::max)
        .sqrt()
}

/// A per-view sensor seed: the scan seed and view index mixed by SplitMix64's finaliser, so
/// neighbouring seeds and views get unrelated streams.
fn view_seed(seed: u64, view: usize) -> u64 {
    crate::seed::finalize(
        seed ^ (view as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15),
    )
}
