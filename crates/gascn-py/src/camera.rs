//! The virtual depth camera (PCN's partial scans) and back-projection of real depth images.

use crate::array::{self, points_out, read_only, table, Depth};
use crate::error::{core_err, IntoPyResult};
use crate::knn::count;
use crate::mesh::Mesh;
use gascn_core::camera::{
    self, Intrinsics, MeshUnits, NoisePreset, ScanConfig, SensorModel, Viewpoints,
};
use gascn_core::{Error, Point3};
use numpy::prelude::*;
use numpy::PyArray2;
use pyo3::prelude::*;
use std::path::PathBuf;

/// One partial scan made by :func:`scan`: what the camera saw and where it was.
///
/// Immutable; its arrays are read-only. ``len(view)`` is the number of points.
#[pyclass(frozen, module = "gascn", name = "View")]
pub(crate) struct View {
    /// float32 (N, 3): the back-projected returns in the mesh's frame (N may be 0).
    #[pyo3(get)]
    points: Py<PyArray2<f32>>,
    /// float64 (4, 4): the camera pose, camera frame (OpenCV: x right, y down, z forward)
    /// → the mesh's frame, as a homogeneous matrix; ``[:3, 3]`` is the camera centre.
    #[pyo3(get)]
    camera_to_object: Py<PyArray2<f64>>,
}

#[pymethods]
impl View {
    /// Number of points N.
    fn __len__(&self, py: Python<'_>) -> usize {
        self.points.bind(py).shape()[0]
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!("View(n={})", self.__len__(py))
    }
}

/// A pixel count (image width or height) taken as a Python int.
fn pixels(value: i64, name: &'static str) -> PyResult<u32> {
    u32::try_from(count(value, name)?).map_err(|_| {
        core_err(Error::invalid(
            name,
            format!("{value}: must be below 2**32"),
        ))
    })
}

/// A view prepared without the GIL: its points and its row-major 4 × 4 pose.
type ViewParts = (Vec<Point3>, Vec<f64>);

/// Scans ``mesh`` with PCN's virtual depth camera: ``views`` random viewpoints on a sphere
/// around the mesh, each rendered as a depth image, degraded by the sensor model and
/// back-projected into the mesh's frame.
///
/// The cameras look at the centre of the mesh's bounding box: the mesh is centred there
/// for the scan, and the points and poses are moved back, so both are in the mesh's own
/// frame. Views are rendered in parallel with the GIL released; the result is deterministic
/// for a seed (independent of the thread count). A view can hold no points (a thin object
/// seen edge-on, heavy dropout); such views are kept, in order.
///
/// Args:
///     mesh: the :class:`Mesh` to scan.
///     views: number of views (PCN: 8), ≥ 1.
///     noise: sensor model, ``"off"`` (the exact render), ``"light"`` or ``"realistic"``
///         (Kinect/RealSense-like axial noise growing with z², dropout, silhouette and
///         grazing-angle losses, 1 mm quantisation); case-insensitive.
///     seed: seed of the camera poses and the noise, ``0 ≤ seed < 2**64``.
///     width: image width in pixels.
///     height: image height in pixels.
///     focal: focal length in pixels (both axes); None scales PCN's 100 px at 160 px wide
///         with ``width``. The principal point is the image centre.
///     distance: camera distance from the bounding-box centre, in the mesh's units; None
///         picks the distance at which the whole object fits the image.
///     elevation: ``(min_deg, max_deg)``: upright cameras within this band of elevations
///         above the horizon of ``up`` (a robot looking down at a table: ``(10, 60)``); None
///         places cameras anywhere on the sphere with a random roll (PCN's protocol).
///     up: the mesh's up direction, three numbers; None is +z. Used with ``elevation``.
///     units: the mesh's length unit, for the sensor model (which is defined in metres):
///         ``"m"``, ``"cm"``, ``"mm"`` or metres per mesh unit (``0.0254`` for inches). The
///         mesh is scanned as if scaled to metres; the views (points and poses) come back in
///         the mesh's own units. None assumes metres and, with the sensor on, refuses a mesh
///         whose bounding-box diagonal is not 0.005–10 (implausible in metres).
///
/// Returns:
///     A list of ``views`` :class:`View` objects, in order.
///
/// Raises:
///     InvalidArgumentError: an unknown ``noise``, ``views`` < 1, a size or ``focal`` that is
///         not positive, a ``distance`` that is not positive and finite, a seed out of range,
///         a mesh without triangles, an unknown ``units``, or no ``units`` for a mesh whose
///         size is implausible in metres (the message names ``units``).
#[pyfunction]
#[pyo3(signature = (
    mesh, views = 8, noise = "realistic", seed = 0, width = 160, height = 120, focal = None,
    distance = None, elevation = None, up = None, units = None
))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn scan(
    py: Python<'_>,
    mesh: &Bound<'_, Mesh>,
    views: i64,
    noise: &str,
    seed: i128,
    width: i64,
    height: i64,
    focal: Option<f64>,
    distance: Option<f64>,
    elevation: Option<(f64, f64)>,
    up: Option<Vec<f64>>,
    units: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<View>> {
    let units = mesh_units(units)?;
    let (w, h) = (pixels(width, "width")?, pixels(height, "height")?);
    // PCN's 100 px at 160 px wide, scaled with the width by default (as the CLI does).
    let f = focal.unwrap_or(100.0 * f64::from(w) / 160.0);
    let viewpoints = match elevation {
        None => Viewpoints::Sphere,
        Some((min_deg, max_deg)) => Viewpoints::Elevation {
            up: up_vector(up.unwrap_or_else(|| vec![0.0, 0.0, 1.0]))?,
            min_deg,
            max_deg,
        },
    };
    let config = ScanConfig {
        views: count(views, "views")?,
        intrinsics: Intrinsics::new(w, h, f, f, f64::from(w) / 2.0, f64::from(h) / 2.0).py()?,
        distance,
        sensor: SensorModel::preset(NoisePreset::parse(noise).py()?),
        viewpoints,
        seed: crate::mesh::seed(seed)?,
        units,
    };
    let mesh = mesh.get().core();
    let parts: Vec<ViewParts> = py
        .detach(|| {
            let scanned = camera::scan_in_place(mesh, &config)?;
            Ok::<_, Error>(
                scanned
                    .into_iter()
                    .map(|v| {
                        let m = v.pose.camera_to_object.to_homogeneous();
                        let pose: Vec<f64> = (0..16).map(|i| m[(i / 4, i % 4)]).collect();
                        (v.cloud.points, pose)
                    })
                    .collect(),
            )
        })
        .py()?;
    parts
        .into_iter()
        .map(|(points, pose)| {
            Ok(View {
                points: read_only(points_out(py, points)?)?.unbind(),
                camera_to_object: read_only(table(py, pose, 4, 4)?)?.unbind(),
            })
        })
        .collect()
}

/// `units`: None (unstated), a unit name or metres per unit.
fn mesh_units(units: Option<&Bound<'_, PyAny>>) -> PyResult<MeshUnits> {
    let Some(u) = units else {
        return Ok(MeshUnits::Unstated);
    };
    let parsed = if let Ok(name) = u.extract::<String>() {
        MeshUnits::parse(&name)
    } else if let Ok(f) = u.extract::<f64>() {
        let m = MeshUnits::MetresPerUnit(f);
        m.validate().map(|()| m)
    } else {
        Err(Error::invalid(
            "units",
            "expected \"m\", \"cm\", \"mm\" or metres per unit (a number)",
        ))
    };
    parsed.py()
}

/// Three finite numbers, not all zero.
pub(crate) fn up_vector(up: Vec<f64>) -> PyResult<[f64; 3]> {
    match up[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(core_err(Error::invalid(
            "up",
            format!("{} numbers; expected three (x, y, z)", up.len()),
        ))),
    }
}

/// Checks a raw-units-per-metre scale.
fn depth_scale_ok(depth_scale: f64) -> PyResult<()> {
    if depth_scale.is_finite() && depth_scale > 0.0 {
        Ok(())
    } else {
        Err(core_err(Error::invalid(
            "depth_scale",
            format!("{depth_scale} must be positive and finite (raw units per metre)"),
        )))
    }
}

/// Back-projects a depth image into camera-frame points (metres; OpenCV frame: x right,
/// y down, z forward).
///
/// Pixel ``(u, v)`` (column, row) with depth ``z`` becomes ``((u − cx)·z/fx, (v − cy)·z/fy,
/// z)``; depth is the distance along the optical axis. Pixels with a depth that is 0,
/// negative or not finite are skipped, and so are those where ``mask`` is 0/False. Points
/// come in row-major pixel order. Runs with the GIL released.
///
/// Args:
///     depth: (H, W) array. ``uint16``: raw sensor units, divided by ``depth_scale`` for
///         metres (as stored in 16-bit depth PNGs). ``float32``/``float64``: metres, and
///         ``depth_scale`` is ignored.
///     intrinsics: ``(fx, fy, cx, cy)`` in pixels, any sequence of four numbers.
///     depth_scale: raw units per metre for uint16 images (1000 for millimetres; YCB uses
///         10000).
///     mask: optional (H, W) bool or integer array; only pixels where it is nonzero are kept.
///
/// Returns:
///     float32 array of shape (N, 3), N the number of valid pixels kept.
///
/// Raises:
///     ShapeError: ``depth`` is not a 2-D uint16/float array, or ``mask`` is not a bool or
///         integer array of the same shape.
///     InvalidArgumentError: ``intrinsics`` is not four numbers, a focal length is not
///         positive and finite, the image is empty, or (uint16) ``depth_scale`` is not
///         positive and finite.
#[pyfunction]
#[pyo3(signature = (depth, intrinsics, depth_scale = 1000.0, mask = None))]
pub(crate) fn depth_to_points<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    intrinsics: Vec<f64>,
    depth_scale: f64,
    mask: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let (image, [h, w]) = array::depth(depth, "depth")?;
    let mask = mask.map(|m| array::mask(m, "mask", [h, w])).transpose()?;
    let &[fx, fy, cx, cy] = intrinsics.as_slice() else {
        return Err(core_err(Error::invalid(
            "intrinsics",
            format!(
                "expected four numbers (fx, fy, cx, cy), got {}",
                intrinsics.len()
            ),
        )));
    };
    let size = |n: usize, name: &'static str| {
        u32::try_from(n).map_err(|_| core_err(Error::invalid(name, format!("{n} pixels"))))
    };
    let (w, h) = (size(w, "width")?, size(h, "height")?);
    let k = Intrinsics::new(w, h, fx, fy, cx, cy).py()?;
    if matches!(image, Depth::Raw(_)) {
        depth_scale_ok(depth_scale)?;
    }
    let pts = py
        .detach(|| {
            let metres = match image {
                #[allow(clippy::cast_possible_truncation)]
                Depth::Raw(raw) => raw
                    .iter()
                    .map(|&r| (f64::from(r) / depth_scale) as f32)
                    .collect(),
                Depth::Metres(m) => m,
            };
            camera::depth_to_points(&metres, w, h, &k, mask.as_deref())
        })
        .py()?;
    points_out(py, pts)
}

/// Reads a 16-bit grayscale depth PNG (as YCB, TUM and most RGB-D drivers write them), with
/// the GIL released.
///
/// Args:
///     path: ``str`` or ``os.PathLike``.
///
/// Returns:
///     uint16 array of shape (H, W) in raw sensor units (0 = no measurement); pass it to
///     :func:`depth_to_points` with the dataset's ``depth_scale``.
///
/// Raises:
///     FileNotFoundError, PermissionError, IsADirectoryError, OSError: the file cannot be read.
///     FormatError: the file is not a decodable image.
///     UnsupportedError: an 8-bit or colour image.
#[pyfunction]
pub(crate) fn read_depth_png(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyArray2<u16>>> {
    let png = py.detach(|| camera::read_depth_png(&path)).py()?;
    table(py, png.data, png.height as usize, png.width as usize)
}
