//! The virtual depth camera: PCN's partial-scan protocol, and back-projection of real depth
//! images.
//!
//! PCN (Yuan et al., 3DV 2018) makes its partial inputs by rendering each complete model from
//! 8 uniformly random viewpoints with a 160 × 120 pinhole camera (focal length 100 px,
//! principal point at the image centre) and back-projecting each depth image into a point
//! cloud in the object's frame. This module reproduces that protocol:
//!
//! - [`Intrinsics`] and the pixel convention (OpenCV frame: x right, y down, z forward; pixel
//!   `(u, v)` centred on image coordinate `(u, v)`; depth = z in metres);
//! - [`Pose`] (camera → object), [`Pose::look_at`], [`random_poses`], [`auto_distance`];
//! - [`render_depth`], an exact, watertight z-buffer rasteriser producing a [`DepthImage`]
//!   with the triangle seen at each pixel;
//! - [`SensorModel`] with [`NoisePreset`]s (axial noise ∝ z², dropout, silhouette and
//!   grazing-angle losses, quantisation);
//! - [`back_project`] (object frame) and [`depth_to_points`] (camera frame);
//! - [`scan`]: `views` random views of a mesh, in parallel, deterministic for a seed
//!   ([`scan_in_place`] for a mesh not centred on its frame's origin);
//! - real images: [`read_depth_png`], [`read_mask_png`], [`depth_png_to_cloud`] and
//!   [`write_depth_png`] for 16-bit PNGs in raw units (millimetres at scale 1000).
//!
//! ```
//! use gascn_core::camera::{scan, ScanConfig, Intrinsics, Pose, render_depth, back_project};
//! use gascn_core::TriMesh;
//!
//! // A unit square in the plane z = 0, seen from 2 m straight above.
//! let mesh = TriMesh::new(
//!     vec![[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]],
//!     vec![[0, 1, 2], [0, 2, 3]],
//! )?;
//! let k = Intrinsics::default();
//! let pose = Pose::look_at([0.0, 0.0, 2.0], [0.0; 3], [0.0, 1.0, 0.0])?;
//! let image = render_depth(&mesh, &k, &pose);
//! assert_eq!(image.depth_at(80, 60), Some(2.0));
//! let cloud = back_project(&image, &k, &pose);
//! assert!(cloud.points.iter().all(|p| p[2].abs() < 1e-5));
//!
//! // PCN's protocol: 8 random views, back-projected into the object frame.
//! let views = scan(&mesh, &ScanConfig { seed: 7, ..ScanConfig::default() })?;
//! assert_eq!(views.len(), 8);
//! # Ok::<(), gascn_core::Error>(())
//! ```

mod depth_image;
mod intrinsics;
mod png;
mod pose;
mod raster;
mod scan;
mod sensor;

pub use depth_image::{back_project, depth_to_points, DepthImage};
pub use intrinsics::Intrinsics;
pub use png::{
    depth_png_to_cloud, read_depth_png, read_mask_png, write_depth_png, DepthPng, Mask,
    DEFAULT_DEPTH_SCALE,
};
pub use pose::{auto_distance, random_poses, sample_poses, Pose, Viewpoints};
pub use raster::{render_depth, NEAR_PLANE};
pub use scan::{
    bounding_radius, scan, scan_in_place, MeshUnits, ScanConfig, View, AUTO_DISTANCE_MARGIN,
    PLAUSIBLE_DIAGONAL_M,
};
pub use sensor::{NoisePreset, SensorModel, GRAZING_RAMP_DEG};

#[cfg(test)]
mod tests;
