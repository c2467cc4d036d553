//! Triangle meshes: the `Mesh` value, mesh files (OBJ, PLY, OFF, STL) and surface sampling.

use crate::array::{indices_i64, points, points_out, read_only, table};
use crate::error::{core_err, IntoPyResult};
use crate::io::PointCloud;
use crate::knn::count;
use gascn_core::mesh::{self as core_mesh, DEFAULT_SAMPLES};
use gascn_core::{Error, TriMesh};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use std::path::PathBuf;

/// A random seed taken as a Python int: outside ``0 ≤ seed < 2**64`` is an
/// `InvalidArgumentError` (not the `OverflowError` an unsigned extraction would raise).
pub(crate) fn seed(value: i128) -> PyResult<u64> {
    u64::try_from(value).map_err(|_| {
        core_err(Error::invalid(
            "seed",
            format!("{value}: must be in 0..2**64"),
        ))
    })
}

/// A triangle mesh: vertices and triangles of vertex indices.
///
/// Immutable; its arrays are read-only (``.copy()`` them to modify). ``len(mesh)`` is the
/// number of triangles.
///
/// Args:
///     vertices: float32/float64 array of shape (V, 3), any memory layout.
///     triangles: integer array (any signed or unsigned dtype) of shape (F, 3), indices into
///         ``vertices``; F may be 0 (such a mesh can be saved but not sampled or scanned).
///
/// Raises:
///     ShapeError: an array has the wrong shape or dtype (float triangle indices included).
///     InvalidArgumentError: a triangle index is negative or not below V.
///     NonFiniteError: a vertex has a NaN/inf coordinate.
#[pyclass(frozen, module = "gascn", name = "Mesh")]
pub(crate) struct Mesh {
    /// The core mesh, for work done with the GIL released.
    mesh: TriMesh,
    /// float32 (V, 3): the vertex positions.
    #[pyo3(get)]
    vertices: Py<PyArray2<f32>>,
    /// int64 (F, 3): the triangles' vertex indices (numpy's index type, so
    /// ``mesh.vertices[mesh.triangles]`` is the (F, 3, 3) array of corners).
    #[pyo3(get)]
    triangles: Py<PyArray2<i64>>,
}

impl Mesh {
    fn from_core(py: Python<'_>, mesh: TriMesh) -> PyResult<Self> {
        let flat: Vec<u32> = mesh.triangles.as_flattened().to_vec();
        Ok(Mesh {
            vertices: read_only(points_out(py, mesh.vertices.clone())?)?.unbind(),
            triangles: read_only(table(py, indices_i64(&flat), mesh.len(), 3)?)?.unbind(),
            mesh,
        })
    }

    /// The core mesh.
    pub(crate) fn core(&self) -> &TriMesh {
        &self.mesh
    }
}

type Bounds<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

#[pymethods]
impl Mesh {
    #[new]
    fn new(
        py: Python<'_>,
        vertices: &Bound<'_, PyAny>,
        triangles: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let v = points(vertices, "vertices")?;
        let t = crate::array::triangles(triangles, "triangles")?;
        Mesh::from_core(py, TriMesh::new(v, t).py()?)
    }

    /// float: the total surface area, in the square of the mesh's units.
    #[getter]
    fn area(&self) -> f64 {
        self.mesh.area()
    }

    /// ``(lo, hi)``: float32 (3,) arrays of the per-axis minimum and maximum of the vertices
    /// (the axis-aligned bounding box), or None for a mesh without vertices.
    #[getter]
    fn bounds<'py>(&self, py: Python<'py>) -> Option<Bounds<'py>> {
        self.mesh
            .bounds()
            .map(|(lo, hi)| (PyArray1::from_slice(py, &lo), PyArray1::from_slice(py, &hi)))
    }

    /// Number of triangles F.
    fn __len__(&self) -> usize {
        self.mesh.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh(vertices={}, triangles={})",
            self.mesh.vertices.len(),
            self.mesh.len()
        )
    }
}

/// Reads a triangle mesh file: OBJ, PLY (ASCII or binary, with a face element), OFF or STL
/// (ASCII or binary).
///
/// The format comes from the extension. Polygons are fan-triangulated; degenerate
/// (zero-area) triangles are dropped, and so are the OBJ vertices no face uses. The file is
/// read with the GIL released.
///
/// Args:
///     path: ``str`` or ``os.PathLike``.
///
/// Raises:
///     FileNotFoundError, PermissionError, IsADirectoryError, OSError: the file cannot be read
///         (``filename`` and ``errno`` are set).
///     FormatError: the file is malformed, or holds no triangle (the message names the file
///         and the problem).
///     UnsupportedError: unknown extension.
#[pyfunction]
pub(crate) fn load_mesh(py: Python<'_>, path: PathBuf) -> PyResult<Mesh> {
    let mesh = py.detach(|| core_mesh::read_mesh(&path)).py()?;
    Mesh::from_core(py, mesh)
}

/// Writes a triangle mesh file, atomically (an error never leaves a half-written file), with
/// the GIL released.
///
/// The format comes from the extension: ``.ply`` (binary little-endian), ``.obj``, ``.off``
/// (text) or ``.stl`` (binary, with face normals).
///
/// Args:
///     path: ``str`` or ``os.PathLike``.
///     mesh: the :class:`Mesh` to write.
///
/// Raises:
///     UnsupportedError: unknown extension.
///     OSError (and subclasses): the file cannot be written.
#[pyfunction]
pub(crate) fn save_mesh(py: Python<'_>, path: PathBuf, mesh: &Bound<'_, Mesh>) -> PyResult<()> {
    let mesh = mesh.get().core();
    py.detach(|| core_mesh::write_mesh(&path, mesh)).py()
}

/// Samples ``n`` points uniformly by area on the surface of ``mesh``, each with the unit
/// normal of the triangle it lies on (right-hand rule on the winding).
///
/// Deterministic: the same mesh, ``n`` and ``seed`` give the same cloud on every run, thread
/// count and platform. Runs with the GIL released. The default ``n`` is PCN's ground-truth
/// size, 16384.
///
/// Args:
///     mesh: the :class:`Mesh` to sample.
///     n: number of points, ≥ 1.
///     seed: random seed, ``0 ≤ seed < 2**64``.
///
/// Returns:
///     A :class:`PointCloud` of ``n`` points with ``normals`` (float32 (n, 3), unit length)
///     and no colours.
///
/// Raises:
///     InvalidArgumentError: ``n`` < 1, a seed out of range, or a mesh of zero total area
///         (no triangles, or only degenerate ones).
#[pyfunction]
// The literal keeps `inspect.signature` readable; the assertion keeps it the core's default.
#[pyo3(signature = (mesh, n = 16384, seed = 0))]
pub(crate) fn sample_surface(
    py: Python<'_>,
    mesh: &Bound<'_, Mesh>,
    n: i64,
    seed: i128,
) -> PyResult<PointCloud> {
    const _: () = assert!(DEFAULT_SAMPLES == 16384);
    let n = count(n, "n")?;
    let seed = crate::mesh::seed(seed)?;
    let mesh = mesh.get().core();
    let cloud = py
        .detach(|| core_mesh::sample_surface(mesh, n, seed))
        .py()?;
    PointCloud::from_core(py, cloud)
}

/// The names of gascn's procedural shape families, in a fixed order.
///
/// Household / robotics objects (``bottle``, ``jar``, ``can``, ``cup``, ``mug``, ``bowl``,
/// ``box``, ``ball``, ``fruit``, ``tool``) then ShapeNet-like furniture (``table``, ``chair``,
/// ``lamp``, ``sofa``, ``cabinet``).
#[pyfunction]
pub(crate) fn shape_categories() -> Vec<&'static str> {
    gascn_core::shapes::Category::ALL
        .iter()
        .map(|c| c.name())
        .collect()
}

/// A random object of one procedural family, as a closed triangle mesh: metres, z up,
/// resting on z = 0, centred on the z axis.
///
/// Deterministic: the same ``category`` and ``seed`` give the same mesh on every machine.
/// What varies in each family is listed in the Rust docs of ``gascn_core::shapes::Category``.
///
/// Args:
///     category: a name from :func:`shape_categories` (case-insensitive).
///     seed: random seed, ``0 ≤ seed < 2**64``.
///
/// Raises:
///     InvalidArgumentError: an unknown category (the message lists the names) or seed.
#[pyfunction]
#[pyo3(signature = (category, seed = 0))]
pub(crate) fn procedural_shape(py: Python<'_>, category: &str, seed: i128) -> PyResult<Mesh> {
    let category: gascn_core::shapes::Category = category.parse().py()?;
    let seed = crate::mesh::seed(seed)?;
    let mesh = py.detach(|| gascn_core::shapes::generate(category, seed));
    Mesh::from_core(py, mesh)
}
