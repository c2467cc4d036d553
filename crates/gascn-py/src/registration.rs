//! Rigid registration (ICP).

use crate::array::{points, read_only, table};
use crate::error::IntoPyResult;
use gascn_core::registration::{self as core_reg, IcpOptions};
use numpy::PyArray2;
use pyo3::prelude::*;

/// The result of :func:`icp`: the rigid transform taking the source onto the destination
/// (``dst ≈ R @ src + t``) and how well it fits.
///
/// Immutable; ``transform`` is read-only.
#[pyclass(frozen, module = "gascn", name = "Registration")]
pub(crate) struct Registration {
    /// float64 (4, 4): the source → destination rigid transform.
    #[pyo3(get)]
    transform: Py<PyArray2<f64>>,
    /// RMSE of the inlier pairs after the last iteration, in the clouds' units.
    #[pyo3(get)]
    rmse: f64,
    /// Fraction of source points that were inliers in the last iteration.
    #[pyo3(get)]
    inlier_fraction: f64,
    /// Iterations run.
    #[pyo3(get)]
    iterations: usize,
    /// Whether the tolerance was reached before ``max_iterations``.
    #[pyo3(get)]
    converged: bool,
}

#[pymethods]
impl Registration {
    fn __repr__(&self) -> String {
        format!(
            "Registration(rmse={:.6e}, inlier_fraction={:.3}, iterations={}, converged={})",
            self.rmse,
            self.inlier_fraction,
            self.iterations,
            if self.converged { "True" } else { "False" }
        )
    }
}

fn init_matrix(obj: &Bound<'_, PyAny>) -> PyResult<[[f64; 4]; 4]> {
    let rows: Vec<Vec<f64>> = obj
        .call_method0("tolist")
        .unwrap_or_else(|_| obj.clone())
        .extract()
        .map_err(|_| crate::error::shape_err("init", "a 4×4 float array", "something else"))?;
    if rows.len() != 4 || rows.iter().any(|r| r.len() != 4) {
        return Err(crate::error::shape_err(
            "init",
            "a 4×4 float array",
            "another shape",
        ));
    }
    Ok([0, 1, 2, 3].map(|r| [0, 1, 2, 3].map(|c| rows[r][c])))
}

/// Rigidly registers ``src`` onto ``dst`` with ICP.
///
/// Correspondences come from an exact kd-tree; each iteration keeps pairs within
/// ``max_distance`` and then the closest ``trim`` fraction, and solves the rigid motion in
/// closed form (SVD for point-to-point; a linearised 6×6 solve with an exact rotation update
/// for point-to-plane). Stops when the inlier RMSE changes by less than ``tolerance``
/// (relative) or after ``max_iterations``.
///
/// Args:
///     src: float32/float64 array (N, 3), the cloud to move.
///     dst: float32/float64 array (M, 3), the cloud to align it to.
///     method: ``"point-to-point"`` or ``"point-to-plane"``.
///     dst_normals: (M, 3) unit normals of ``dst`` for point-to-plane (e.g.
///         ``Completion.normals``); estimated from 20 neighbours when None.
///     max_iterations: iteration cap.
///     tolerance: relative RMSE change that counts as converged.
///     max_distance: reject pairs farther apart than this (clouds' units); None = no gate.
///     trim: keep this fraction of the closest pairs, in (0, 1].
///     init: (4, 4) starting transform; None translates the centroids onto each other.
///
/// Returns:
///     Registration: ``transform`` (4, 4) float64, ``rmse``, ``inlier_fraction``,
///     ``iterations``, ``converged``.
///
/// Raises:
///     ShapeError, EmptyCloudError, NonFiniteError: unusable inputs.
///     InvalidArgumentError: bad options, too few points, collinear source points, no
///         inliers, or a degenerate point-to-plane system.
#[pyfunction]
#[pyo3(signature = (src, dst, method = "point-to-point", dst_normals = None, max_iterations = 50, tolerance = 1e-6, max_distance = None, trim = 1.0, init = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn icp(
    py: Python<'_>,
    src: &Bound<'_, PyAny>,
    dst: &Bound<'_, PyAny>,
    method: &str,
    dst_normals: Option<&Bound<'_, PyAny>>,
    max_iterations: usize,
    tolerance: f64,
    max_distance: Option<f64>,
    trim: f64,
    init: Option<&Bound<'_, PyAny>>,
) -> PyResult<Registration> {
    let (s, d) = (points(src, "src")?, points(dst, "dst")?);
    let normals = dst_normals.map(|n| points(n, "dst_normals")).transpose()?;
    let options = IcpOptions {
        method: method.parse().py()?,
        max_iterations,
        tolerance,
        max_distance,
        trim,
        init: init.map(init_matrix).transpose()?,
        ..IcpOptions::default()
    };
    let r = py
        .detach(|| core_reg::icp(&s, &d, normals.as_deref(), &options))
        .py()?;
    let flat: Vec<f64> = r.transform.iter().flatten().copied().collect();
    Ok(Registration {
        transform: read_only(table(py, flat, 4, 4)?)?.unbind(),
        rmse: r.rmse,
        inlier_fraction: r.inlier_fraction,
        iterations: r.iterations,
        converged: r.converged,
    })
}
