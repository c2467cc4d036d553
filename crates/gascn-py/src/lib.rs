//! `gascn._gascn`: the Python extension module of gascn.
//!
//! A thin layer over `gascn-core`: it converts NumPy arrays in and out ([`array`]), maps the
//! core's errors to a Python exception hierarchy ([`error`]) and releases the GIL for the work.
//! No algorithm lives here. The Python package `gascn` (in `python/gascn/`) re-exports this
//! module; its docstrings are the `///` comments below, its stubs `python/gascn/_gascn.pyi`.

mod array;
mod camera;
mod complete;
mod error;
mod grid;
mod io;
mod knn;
mod mesh;
mod metrics;
mod registration;

use pyo3::prelude::*;

/// GASCN shape completion: a trained completion model (:class:`Completer`, with a bundled
/// default) and its evaluation (:func:`evaluate`), exact kNN, Chamfer distance / F-score,
/// point-cloud and mesh I/O, surface sampling, PCN's virtual depth camera, depth-image
/// back-projection and the adaptive-grid densification, on NumPy arrays.
///
/// Point arrays are (N, 3), float32 or float64, in any memory layout; coordinates are
/// processed in float32 with float64 accumulation. Long work runs with the GIL released.
#[pymodule]
fn _gascn(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    for (name, class) in error::Exceptions::get(py)?.all() {
        m.add(name, class.clone_ref(py))?;
    }
    m.add_class::<metrics::ChamferResult>()?;
    m.add_class::<io::PointCloud>()?;
    m.add_class::<mesh::Mesh>()?;
    m.add_class::<camera::View>()?;
    m.add_class::<complete::Completer>()?;
    m.add_class::<complete::Completion>()?;
    m.add_class::<registration::Registration>()?;
    m.add_function(wrap_pyfunction!(registration::icp, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::chamfer_distance, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::f_score, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metrics_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::chamfer, m)?)?;
    m.add_function(wrap_pyfunction!(knn::knn, m)?)?;
    m.add_function(wrap_pyfunction!(knn::knn_batch, m)?)?;
    m.add_function(wrap_pyfunction!(knn::nearest, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_point_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_point_cloud_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_point_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(complete::set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(complete::get_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(grid::densify, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::load_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::shape_categories, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::procedural_shape, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::save_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::sample_surface, m)?)?;
    m.add_function(wrap_pyfunction!(camera::scan, m)?)?;
    m.add_function(wrap_pyfunction!(camera::depth_to_points, m)?)?;
    m.add_function(wrap_pyfunction!(camera::read_depth_png, m)?)?;
    Ok(())
}
