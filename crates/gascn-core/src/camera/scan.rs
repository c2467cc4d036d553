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

/// How to scan one object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanConfig {
    /// Number of views (PCN: 8).
    pub views: usize,
    /// The virtual camera (default: PCN's 160 × 120, f = 100 px).
    pub intrinsics: Intrinsics,
    /// Camera distance from the object-frame origin, metres; `None` = [`auto_distance`] of the
    /// mesh's bounding sphere about the origin with [`AUTO_DISTANCE_MARGIN`].
    pub distance: Option<f64>,
    /// The sensor imperfections applied to each render (default: off).
    pub sensor: SensorModel,
    /// Where the cameras stand (default: anywhere on the sphere, PCN's protocol).
    pub viewpoints: Viewpoints,
    /// Seed of the camera poses and the sensor noise.
    pub seed: u64,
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
        }
    }
}

/// One partial scan: where the camera was and what it saw.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The camera pose (camera → object frame).
    pub pose: Pose,
    /// The back-projected returns in the object frame, metres (no normals or colours).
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
/// Fails when `views` is 0, the mesh has no triangles, the distance is not positive and
/// finite, or the intrinsics or sensor parameters are invalid.
pub fn scan(mesh: &TriMesh, config: &ScanConfig) -> Result<Vec<View>> {
    config.intrinsics.validate()?;
    config.sensor.validate()?;
    if config.views == 0 {
        return Err(Error::invalid("views", "at least one view is needed"));
    }
    if mesh.is_empty() {
        return Err(Error::invalid("mesh", "the mesh has no triangles"));
    }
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
