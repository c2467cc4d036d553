//! Chamfer distance, F-score and the nearest-point queries behind them.

use crate::array::{indices_i64, points, read_only};
use crate::error::{core_err, IntoPyResult};
use gascn_core::chamfer::{self as core_chamfer, Metrics, DEFAULT_TAU};
use gascn_core::{Error, Point3};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

// The Python signatures spell the default `tau = 0.01` (so `help()` and the stubs show it).
const _: () = assert!(DEFAULT_TAU == 0.01);

fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("cd_l1", m.cd_l1)?;
    d.set_item("cd_l2", m.cd_l2)?;
    d.set_item("f_score", m.f_score)?;
    d.set_item("precision", m.precision)?;
    d.set_item("recall", m.recall)?;
    d.set_item("tau", m.tau)?;
    d.set_item("n_pred", m.n_pred)?;
    d.set_item("n_gt", m.n_gt)?;
    Ok(d)
}

/// Both clouds of a pair, converted, then the metrics with the GIL released.
fn pair_metrics(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    names: [&str; 2],
    tau: f64,
) -> PyResult<Metrics> {
    let (a, b) = (points(a, names[0])?, points(b, names[1])?);
    py.detach(|| core_chamfer::metrics(&a, &b, tau)).py()
}

/// Chamfer distance between two point clouds.
///
/// With ``d(a→B)`` the Euclidean distance from a point of ``a`` to its nearest point of ``b``:
///
/// - ``kind="l1"``: CD-L1 = ½ (mean d(a→B) + mean d(b→A)), unsquared distances, halved
///   (PoinTr's ``ChamferDistanceL1``).
/// - ``kind="l2"``: CD-L2 = mean d(a→B)² + mean d(b→A)², squared distances, summed, no ½
///   (PoinTr's ``ChamferDistanceL2``).
///
/// Raw values in the clouds' units (papers often quote CD-L1 ×10³ and CD-L2 ×10⁴).
/// Nearest neighbours are exact; coordinates are processed in float32, sums in float64.
///
/// Args:
///     a: float32/float64 array of shape (N, 3), any memory layout.
///     b: float32/float64 array of shape (M, 3).
///     kind: ``"l1"`` or ``"l2"``.
///
/// Raises:
///     ShapeError: an input is not an (N, 3) float array.
///     EmptyCloudError, NonFiniteError: an input is empty or has a NaN/inf coordinate.
///     InvalidArgumentError: ``kind`` is not ``"l1"`` or ``"l2"``.
#[pyfunction]
#[pyo3(signature = (a, b, kind = "l1"))]
pub(crate) fn chamfer_distance(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    kind: &str,
) -> PyResult<f64> {
    let l1 = match kind {
        "l1" | "L1" => true,
        "l2" | "L2" => false,
        other => {
            return Err(core_err(Error::invalid(
                "kind",
                format!("{other:?}: expected \"l1\" or \"l2\""),
            )));
        }
    };
    let m = pair_metrics(py, a, b, ["a", "b"], DEFAULT_TAU)?;
    Ok(if l1 { m.cd_l1 } else { m.cd_l2 })
}

/// F-score at threshold ``tau`` between a prediction ``a`` and a ground truth ``b``.
///
/// F = 2PR / (P + R), with precision P the fraction of points of ``a`` strictly closer than
/// ``tau`` to ``b`` and recall R the fraction of points of ``b`` strictly closer than ``tau`` to
/// ``a``; 0 when P + R = 0. ``tau`` is an unsquared distance in the clouds' units.
///
/// Raises:
///     ShapeError, EmptyCloudError, NonFiniteError: as :func:`chamfer_distance`.
///     InvalidArgumentError: ``tau`` is not positive and finite.
#[pyfunction]
#[pyo3(signature = (a, b, tau = 0.01))]
pub(crate) fn f_score(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    tau: f64,
) -> PyResult<f64> {
    Ok(pair_metrics(py, a, b, ["a", "b"], tau)?.f_score)
}

/// All scalar metrics of a prediction against a ground truth, as a dict (the same as
/// :func:`evaluate`).
///
/// Keys: ``cd_l1``, ``cd_l2``, ``f_score``, ``precision``, ``recall``, ``tau`` (floats) and
/// ``n_pred``, ``n_gt`` (ints). See :func:`chamfer_distance` and :func:`f_score` for the
/// definitions.
///
/// Raises:
///     ShapeError, EmptyCloudError, NonFiniteError, InvalidArgumentError: as :func:`f_score`.
#[pyfunction]
#[pyo3(signature = (pred, gt, tau = 0.01))]
pub(crate) fn metrics<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
    tau: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let m = pair_metrics(py, pred, gt, ["pred", "gt"], tau)?;
    metrics_dict(py, &m)
}

/// Scores a completion against the ground truth: Chamfer distances and F-score, as a dict.
///
/// The entry point for judging :meth:`Completer.complete` (pass ``completion.fine`` as
/// ``pred``); the same computation as :func:`metrics`. Both clouds must be in the same units
/// and frame (a completion is in its input's), and so are the results.
///
/// Args:
///     pred: float32/float64 array of shape (N, 3), the prediction.
///     gt: float32/float64 array of shape (M, 3), the ground truth.
///     tau: F-score threshold, an unsquared distance in the clouds' units (0.01: 1 cm for
///         clouds in metres).
///
/// Returns:
///     A dict: ``cd_l1`` (½ (mean d(pred→GT) + mean d(GT→pred)), in the clouds' units),
///     ``cd_l2`` (mean d(pred→GT)² + mean d(GT→pred)², in units squared), ``f_score``,
///     ``precision`` (fraction of ``pred`` closer than ``tau`` to ``gt``), ``recall``
///     (fraction of ``gt`` closer than ``tau`` to ``pred``), and ``tau``, ``n_pred``,
///     ``n_gt``. Identical clouds give CD 0 and F-score 1.
///
/// Raises:
///     ShapeError: an input is not an (N, 3) float array.
///     EmptyCloudError, NonFiniteError: an input is empty or has a NaN/inf coordinate.
///     InvalidArgumentError: ``tau`` is not positive and finite.
#[pyfunction]
#[pyo3(signature = (pred, gt, tau = 0.01))]
pub(crate) fn evaluate<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
    tau: f64,
) -> PyResult<Bound<'py, PyDict>> {
    metrics(py, pred, gt, tau)
}

/// :func:`metrics` for a batch of (prediction, ground truth) pairs, computed in parallel.
///
/// Args:
///     preds: sequence of (N_i, 3) float arrays.
///     gts: sequence of (M_i, 3) float arrays, as many as ``preds``.
///     tau: F-score threshold.
///
/// Returns:
///     One metrics dict per pair, in order.
///
/// Raises:
///     InvalidArgumentError: the sequences differ in length, or ``tau`` is invalid.
///     ShapeError, EmptyCloudError, NonFiniteError: for the first bad cloud (the message
///     names its position).
#[pyfunction]
#[pyo3(signature = (preds, gts, tau = 0.01))]
pub(crate) fn metrics_batch<'py>(
    py: Python<'py>,
    preds: Vec<Bound<'py, PyAny>>,
    gts: Vec<Bound<'py, PyAny>>,
    tau: f64,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    if preds.len() != gts.len() {
        let why = format!(
            "{} ground truths for {} predictions",
            gts.len(),
            preds.len()
        );
        return Err(core_err(Error::invalid("gts", why)));
    }
    let preds: Vec<Vec<Point3>> = preds
        .iter()
        .enumerate()
        .map(|(i, p)| points(p, &format!("preds[{i}]")))
        .collect::<PyResult<_>>()?;
    let gts: Vec<Vec<Point3>> = gts
        .iter()
        .enumerate()
        .map(|(i, g)| points(g, &format!("gts[{i}]")))
        .collect::<PyResult<_>>()?;
    let ms = py
        .detach(|| {
            let pairs: Vec<(&[Point3], &[Point3])> = preds
                .iter()
                .zip(&gts)
                .map(|(p, g)| (p.as_slice(), g.as_slice()))
                .collect();
            core_chamfer::metrics_batch(&pairs, tau)
        })
        .py()?;
    ms.iter().map(|m| metrics_dict(py, m)).collect()
}

/// The result of :func:`chamfer`: the scalar metrics and the nearest neighbours both ways.
///
/// Immutable; its arrays are read-only (``.copy()`` them to modify).
#[pyclass(frozen, module = "gascn", name = "ChamferResult")]
pub(crate) struct ChamferResult {
    /// CD-L1 = ½ (mean d(pred→GT) + mean d(GT→pred)), in the clouds' units.
    #[pyo3(get)]
    cd_l1: f64,
    /// CD-L2 = mean d(pred→GT)² + mean d(GT→pred)², in the clouds' units squared.
    #[pyo3(get)]
    cd_l2: f64,
    /// F-score at ``tau``.
    #[pyo3(get)]
    f_score: f64,
    /// Fraction of predicted points strictly closer than ``tau`` to the ground truth.
    #[pyo3(get)]
    precision: f64,
    /// Fraction of ground-truth points strictly closer than ``tau`` to the prediction.
    #[pyo3(get)]
    recall: f64,
    /// The F-score threshold used.
    #[pyo3(get)]
    tau: f64,
    /// Number of predicted points N.
    #[pyo3(get)]
    n_pred: usize,
    /// Number of ground-truth points M.
    #[pyo3(get)]
    n_gt: usize,
    /// float64 (N,): distance from each predicted point to its nearest ground-truth point.
    #[pyo3(get)]
    dist_pred_to_gt: Py<PyArray1<f64>>,
    /// int64 (N,): index into ``gt`` of each predicted point's nearest ground-truth point.
    #[pyo3(get)]
    idx_pred_to_gt: Py<PyArray1<i64>>,
    /// float64 (M,): distance from each ground-truth point to its nearest predicted point.
    #[pyo3(get)]
    dist_gt_to_pred: Py<PyArray1<f64>>,
    /// int64 (M,): index into ``pred`` of each ground-truth point's nearest predicted point.
    #[pyo3(get)]
    idx_gt_to_pred: Py<PyArray1<i64>>,
}

#[pymethods]
impl ChamferResult {
    fn __repr__(&self) -> String {
        format!(
            "ChamferResult(cd_l1={}, cd_l2={}, f_score={}, precision={}, recall={}, tau={}, n_pred={}, n_gt={})",
            self.cd_l1, self.cd_l2, self.f_score, self.precision, self.recall, self.tau, self.n_pred, self.n_gt
        )
    }
}

/// Chamfer distance, F-score and per-point nearest neighbours of ``pred`` against ``gt``, in one
/// pass (each kd-tree is built once).
///
/// Distances are Euclidean (unsquared), exact, evaluated in float64 from the float32
/// coordinates; ties go to the smaller index.
///
/// Raises:
///     ShapeError, EmptyCloudError, NonFiniteError, InvalidArgumentError: as :func:`metrics`.
#[pyfunction]
#[pyo3(signature = (pred, gt, tau = 0.01))]
pub(crate) fn chamfer(
    py: Python<'_>,
    pred: &Bound<'_, PyAny>,
    gt: &Bound<'_, PyAny>,
    tau: f64,
) -> PyResult<ChamferResult> {
    let (p, g) = (points(pred, "pred")?, points(gt, "gt")?);
    let (r, i_pg, i_gp) = py
        .detach(|| {
            core_chamfer::chamfer(&p, &g, tau).map(|r| {
                let (a, b) = (
                    indices_i64(&r.pred_to_gt.indices),
                    indices_i64(&r.gt_to_pred.indices),
                );
                (r, a, b)
            })
        })
        .py()?;
    let m = r.metrics;
    Ok(ChamferResult {
        cd_l1: m.cd_l1,
        cd_l2: m.cd_l2,
        f_score: m.f_score,
        precision: m.precision,
        recall: m.recall,
        tau: m.tau,
        n_pred: m.n_pred,
        n_gt: m.n_gt,
        dist_pred_to_gt: read_only(PyArray1::from_vec(py, r.pred_to_gt.distances))?.unbind(),
        idx_pred_to_gt: read_only(PyArray1::from_vec(py, i_pg))?.unbind(),
        dist_gt_to_pred: read_only(PyArray1::from_vec(py, r.gt_to_pred.distances))?.unbind(),
        idx_gt_to_pred: read_only(PyArray1::from_vec(py, i_gp))?.unbind(),
    })
}
