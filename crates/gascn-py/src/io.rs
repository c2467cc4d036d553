//! Point-cloud files (PLY, PCD, NPY, XYZ) and the `PointCloud` value returned by reading.

use crate::array::{
    colors, colors_out, coords, points, points_out, positions_out, read_only, Cloud,
};
use crate::error::IntoPyResult;
use gascn_core::io::{self, Format};
use numpy::prelude::*;
use numpy::{PyArray2, PyUntypedArray};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::PathBuf;

/// A point cloud: points with optional per-point normals and colours.
///
/// Immutable; its arrays are read-only (``.copy()`` them to modify).
///
/// Args:
///     points: float32/float64 array of shape (N, 3); its precision is kept (a float64 cloud
///         is written with float64 coordinates).
///     normals: optional float array of shape (N, 3).
///     colors: optional uint8 array of shape (N, 3), RGB in 0..255.
///
/// Raises:
///     ShapeError: an array has the wrong shape or dtype.
///     InvalidArgumentError: ``normals`` or ``colors`` has a length other than N.
#[pyclass(frozen, module = "gascn", name = "PointCloud")]
pub(crate) struct PointCloud {
    /// float32 or float64 (N, 3): the point positions; float64 when the file stores float64
    /// coordinates (or the cloud was made from a float64 array).
    #[pyo3(get)]
    points: Py<PyUntypedArray>,
    /// float32 (N, 3) unit normals, or None when the source had none.
    #[pyo3(get)]
    normals: Option<Py<PyArray2<f32>>>,
    /// uint8 (N, 3) RGB colours, or None when the source had none.
    #[pyo3(get)]
    colors: Option<Py<PyArray2<u8>>>,
}

impl PointCloud {
    pub(crate) fn from_core(py: Python<'_>, c: gascn_core::PointCloud) -> PyResult<Self> {
        Ok(PointCloud {
            points: read_only(positions_out(py, c.points, c.points_f64)?)?.unbind(),
            normals: c
                .normals
                .map(|n| Ok::<_, PyErr>(read_only(points_out(py, n)?)?.unbind()))
                .transpose()?,
            colors: c
                .colors
                .map(|n| Ok::<_, PyErr>(read_only(colors_out(py, n)?)?.unbind()))
                .transpose()?,
        })
    }

    /// Number of points (rows of `points`).
    fn len(&self, py: Python<'_>) -> usize {
        self.points.bind(py).shape()[0]
    }

    /// Copies the arrays back into a core cloud (for writing).
    fn to_core(&self, py: Python<'_>) -> PyResult<gascn_core::PointCloud> {
        let mut cloud = core_positions(coords(self.points.bind(py).as_any(), "points")?);
        cloud.normals = self
            .normals
            .as_ref()
            .map(|n| points(n.bind(py).as_any(), "normals"))
            .transpose()?;
        cloud.colors = self
            .colors
            .as_ref()
            .map(|c| colors(c.bind(py).as_any(), "colors"))
            .transpose()?;
        Ok(cloud)
    }
}

#[pymethods]
impl PointCloud {
    #[new]
    #[pyo3(signature = (points, normals = None, colors = None))]
    fn new(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        normals: Option<&Bound<'_, PyAny>>,
        colors: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let c = core_cloud(points, normals, colors)?;
        PointCloud::from_core(py, c)
    }

    /// Number of points N.
    fn __len__(&self, py: Python<'_>) -> usize {
        self.len(py)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "PointCloud(n={}, normals={}, colors={})",
            self.len(py),
            py_bool(self.normals.is_some()),
            py_bool(self.colors.is_some())
        )
    }
}

fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

/// Arrays (or a `PointCloud` in `points`) as a core cloud, lengths checked.
fn core_cloud(
    points_arg: &Bound<'_, PyAny>,
    normals: Option<&Bound<'_, PyAny>>,
    colors_arg: Option<&Bound<'_, PyAny>>,
) -> PyResult<gascn_core::PointCloud> {
    let py = points_arg.py();
    let mut base = match points_arg.cast::<PointCloud>() {
        Ok(pc) => pc.get().to_core(py)?,
        Err(_) => core_positions(coords(points_arg, "points")?),
    };
    if let Some(n) = normals {
        base.normals = Some(points(n, "normals")?);
    }
    if let Some(c) = colors_arg {
        base.colors = Some(colors(c, "colors")?);
    }
    let exact = base.points_f64.take();
    let mut cloud = gascn_core::PointCloud::new(base.points, base.normals, base.colors).py()?;
    cloud.points_f64 = exact;
    Ok(cloud)
}

/// A bare core cloud of `positions`, float64 kept.
fn core_positions(positions: Cloud) -> gascn_core::PointCloud {
    match positions {
        Cloud::F32(p) => gascn_core::PointCloud::from_points(p),
        Cloud::F64(p) => gascn_core::PointCloud::from_points_f64(p),
    }
}

/// Reads a point cloud file: PLY (ASCII or binary), PCD (ASCII, binary or
/// binary_compressed), NPY ((N, 3) float32/float64) or XYZ text (``x y z`` or
/// ``x y z nx ny nz`` per line; ``.xyz``, ``.txt``, ``.pts``).
///
/// The format comes from the extension, the encoding from the file itself. The file is read
/// with the GIL released. ``points`` is float64 when the file stores float64 coordinates (PLY
/// ``double``, PCD ``F 8``, NPY float64, XYZ text with more digits than float32 holds), else
/// float32.
///
/// Args:
///     path: ``str`` or ``os.PathLike``.
///
/// Raises:
///     FileNotFoundError, PermissionError, IsADirectoryError, OSError: the file cannot be read
///         (``filename`` and ``errno`` are set).
///     FormatError: the file is malformed (the message names the file and the problem).
///     UnsupportedError: unknown extension or an unsupported feature of the format.
///     EmptyCloudError, NonFiniteError: the file holds no points or a NaN/inf coordinate.
#[pyfunction]
pub(crate) fn read_point_cloud(py: Python<'_>, path: PathBuf) -> PyResult<PointCloud> {
    let c = py.detach(|| io::read_point_cloud(&path)).py()?;
    PointCloud::from_core(py, c)
}

/// Reads a point cloud from the bytes of a file (PLY, PCD, NPY or XYZ), as
/// :func:`read_point_cloud` reads the file itself: for bytes that come from elsewhere (an
/// object store, Ray's ``read_binary_files``, a network message).
///
/// Parsed with the GIL released.
///
/// Args:
///     data: the file's bytes (``bytes``, ``bytearray`` or ``memoryview``).
///     name: the file's name or path: its extension picks the format unless ``format`` is
///         given, and every error message names it.
///     format: ``"ply"``, ``"pcd"``, ``"npy"`` or ``"xyz"`` (any name :func:`write_point_cloud`
///         accepts; the encoding comes from the data's own header); None picks it from ``name``.
///
/// Raises:
///     FormatError: the data is malformed (the message names ``name`` and the problem).
///     UnsupportedError: no ``format`` and an unknown extension, or an unsupported feature.
///     InvalidArgumentError: unknown ``format``.
///     EmptyCloudError, NonFiniteError: no points, or a NaN/inf coordinate.
#[pyfunction]
#[pyo3(signature = (data, name, format = None))]
pub(crate) fn read_point_cloud_bytes(
    py: Python<'_>,
    data: &Bound<'_, PyAny>,
    name: PathBuf,
    format: Option<&str>,
) -> PyResult<PointCloud> {
    let format = match format {
        Some(f) => Format::parse(f),
        None => Format::from_path(&name),
    }
    .py()?;
    // `bytes` is immutable, so it is parsed in place with the GIL released; other bytes-like
    // objects (bytearray, memoryview) are copied into one first, as `bytes(data)` does (the
    // buffer protocol is outside the stable ABI this module is built for).
    let bytes: Bound<'_, PyBytes> = match data.cast::<PyBytes>() {
        Ok(b) => b.clone(),
        Err(_) => py.get_type::<PyBytes>().call1((data,))?.cast_into()?,
    };
    let slice = bytes.as_bytes();
    let c = py
        .detach(|| io::read_point_cloud_bytes(slice, format, &name))
        .py()?;
    PointCloud::from_core(py, c)
}

/// Writes a point cloud file, atomically (an error never leaves a half-written file).
///
/// Args:
///     path: ``str`` or ``os.PathLike``.
///     points: float array of shape (N, 3), or a :class:`PointCloud` (whose normals and
///         colours are written unless ``normals``/``colors`` replace them). float64 points
///         are written as float64 coordinates (PLY ``double``, PCD ``F 8``, NPY float64, XYZ
///         at full precision), float32 ones as float32: pass ``points.astype(np.float32)``
///         for a float32 file.
///     normals: optional float array of shape (N, 3).
///     colors: optional uint8 array of shape (N, 3).
///     format: ``"ply"`` (= ``"ply-le"``), ``"ply-ascii"``, ``"ply-le"``, ``"ply-be"``,
///         ``"pcd"`` (= ``"pcd-binary"``), ``"pcd-ascii"``, ``"pcd-binary"``,
///         ``"pcd-compressed"``, ``"npy"`` or ``"xyz"``; None picks it from the extension.
///         NPY keeps points only; XYZ keeps points and normals.
///
/// Raises:
///     ShapeError: an array has the wrong shape or dtype.
///     InvalidArgumentError: unknown ``format``, or attribute lengths that differ from N.
///     UnsupportedError: no ``format`` and an unknown extension.
///     EmptyCloudError, NonFiniteError: no points, or a NaN/inf coordinate.
///     OSError (and subclasses): the file cannot be written.
#[pyfunction]
#[pyo3(signature = (path, points, normals = None, colors = None, format = None))]
pub(crate) fn write_point_cloud(
    py: Python<'_>,
    path: PathBuf,
    points: &Bound<'_, PyAny>,
    normals: Option<&Bound<'_, PyAny>>,
    colors: Option<&Bound<'_, PyAny>>,
    format: Option<&str>,
) -> PyResult<()> {
    let format = format.map(Format::parse).transpose().py()?;
    let cloud = core_cloud(points, normals, colors)?;
    py.detach(|| match format {
        Some(f) => io::write_point_cloud_as(&path, &cloud, f),
        None => io::write_point_cloud(&path, &cloud),
    })
    .py()
}
