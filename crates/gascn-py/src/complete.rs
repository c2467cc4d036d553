//! Shape completion: the `Completer` (a loaded model) and the `Completion` it returns.

use crate::array::{coords, points_out, positions_out, read_only, Cloud};
use crate::camera::up_vector;
use crate::error::{core_err, core_err_in, IntoPyResult};
use crate::knn::count;
use gascn_core::complete::{self as core_complete, CompleterOptions};
use gascn_core::model::Precision;
use gascn_core::{Coords, Error, Point3, Point3d};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyUntypedArray};
use pyo3::prelude::*;
use std::path::PathBuf;

/// One completed cloud, in the input's units and frame.
///
/// Immutable; its arrays are read-only (``.copy()`` them to modify). M is the model's number
/// of coarse points (:attr:`Completer.coarse_points`), F = M·g² its number of fine points
/// (:attr:`Completer.fine_points`). ``coarse`` and ``fine`` have the input's precision: float64
/// for a float64 input (mapped back in float64, so coordinates far from the origin keep their
/// digits), else float32.
#[pyclass(frozen, module = "gascn", name = "Completion")]
pub(crate) struct Completion {
    /// float32 or float64 (M, 3): the coarse cloud ``P_c``, in the input's units and frame
    /// (float64 when the input was).
    #[pyo3(get)]
    coarse: Py<PyUntypedArray>,
    /// float32 or float64 (F, 3): the dense completed cloud ``P_f``, in the input's units and
    /// frame (float64 when the input was).
    #[pyo3(get)]
    fine: Py<PyUntypedArray>,
    /// float32 (F, 3) unit normals of the fine points (each is the normal of the coarse point
    /// whose grid patch it grew from), in the input's frame; None for a folding-decoder model.
    #[pyo3(get)]
    normals: Option<Py<PyArray2<f32>>>,
    /// float32 (M, 3) unit normals of the coarse points, or None (folding decoder).
    #[pyo3(get)]
    coarse_normals: Option<Py<PyArray2<f32>>>,
    /// float32 (M,): σ, the size of each coarse point's grid patch, in the input's units; None
    /// for a folding-decoder model.
    #[pyo3(get)]
    sigma: Option<Py<PyArray1<f32>>>,
    /// int: the number of points of the input cloud (before resampling).
    #[pyo3(get)]
    input_points: usize,
}

impl Completion {
    fn from_core(py: Python<'_>, c: core_complete::Completion) -> PyResult<Self> {
        let cloud = |p: Vec<Point3>| Ok::<_, PyErr>(read_only(points_out(py, p)?)?.unbind());
        let positions = |p: Vec<Point3>, exact: Option<Vec<Point3d>>| {
            Ok::<_, PyErr>(read_only(positions_out(py, p, exact)?)?.unbind())
        };
        Ok(Completion {
            coarse: positions(c.coarse, c.coarse_f64)?,
            fine: positions(c.fine, c.fine_f64)?,
            normals: c.normals.map(cloud).transpose()?,
            coarse_normals: c.coarse_normals.map(cloud).transpose()?,
            sigma: c
                .sigma
                .map(|s| read_only(PyArray1::from_vec(py, s)).map(Bound::unbind))
                .transpose()?,
            input_points: c.input_points,
        })
    }
}

#[pymethods]
impl Completion {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Completion(input_points={}, coarse={}, fine={}, normals={})",
            self.input_points,
            self.coarse.bind(py).shape()[0],
            self.fine.bind(py).shape()[0],
            if self.normals.is_some() {
                "True"
            } else {
                "False"
            },
        )
    }
}

/// A loaded completion model: turns partial scans into dense completed clouds with normals.
///
/// Each cloud is (optionally) rotated so that ``up`` becomes +z, centred and scaled to the
/// model's unit frame, resampled to ``input_points``, completed, and mapped back: every output
/// is in the input's units and frame. Resampling is seeded, so one cloud always gives one
/// answer. The network runs with the GIL released; one ``Completer`` may be shared by threads
/// (their calls take turns on the model, which already uses every core).
///
/// Args:
///     model: path (``str`` or ``os.PathLike``) of a ``.safetensors`` checkpoint written by
///         ``gascn-cli train``; None loads the default model bundled with gascn
///         (``gascn-cpu-default``: 16,384 points with normals, see ``MODEL_CARD.md``).
///     device: ``"auto"`` (CUDA when libtorch sees a GPU, else the CPU), ``"cpu"``,
///         ``"cuda"`` or ``"cuda:N"``.
///     input_points: resample every cloud to this many points before the network (the
///         training size, 2048); None feeds each cloud as it is.
///     up: the scan's up direction, three numbers in the scan's frame (any length, e.g. minus
///         gravity); None: the scan is already z-up, like the training data.
///     precision: ``"fp32"``, ``"bf16"`` or ``"auto"`` (the Linear layers' arithmetic; ``auto``: bf16
///         where the CPU has it natively, AVX512-BF16, else fp32).
///     batch_size: clouds per forward pass in :meth:`complete_batch`, ≥ 1.
///     seed: seed of the input resampling, ``0 ≤ seed < 2**64``.
///     keep_input: put the scan's own points back where it has returns (the output keeps its
///         size; the network's points fill only what the scan did not see), and carve the
///         predicted points off a planar scan's footprint or, with ``camera``, in the space the
///         camera saw empty. Default true; false gives the network's raw output.
///
/// Raises:
///     FileNotFoundError, PermissionError, OSError: the checkpoint cannot be read
///         (``filename`` is set).
///     FormatError: the checkpoint is not a valid gascn checkpoint (the message names it).
///     InvalidArgumentError: an unknown ``device`` or ``precision``, ``input_points`` or
///         ``batch_size`` below 1, an ``up`` that is not three numbers or is zero/non-finite,
///         a seed out of range.
///     TorchError: libtorch failed (e.g. the CUDA device does not exist).
#[pyclass(frozen, module = "gascn", name = "Completer")]
pub(crate) struct Completer {
    inner: core_complete::Completer,
}

#[pymethods]
impl Completer {
    #[new]
    // `Some(2048)` would show as `...` in the generated signature: spelled out here.
    #[pyo3(
        signature = (
            model = None, device = "auto", input_points = Some(2048), up = None,
            precision = "fp32", batch_size = 8, seed = 0, keep_input = true
        ),
        text_signature = "(model=None, device='auto', input_points=2048, up=None, \
                          precision='fp32', batch_size=8, seed=0, keep_input=True)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: Option<PathBuf>,
        device: &str,
        input_points: Option<i64>,
        up: Option<Vec<f64>>,
        precision: &str,
        batch_size: i64,
        seed: i128,
        keep_input: bool,
    ) -> PyResult<Self> {
        #[allow(clippy::cast_possible_truncation)]
        let up = up.map(up_vector).transpose()?.map(|v| v.map(|x| x as f32));
        let options = CompleterOptions {
            device: device.to_owned(),
            input_points: input_points.map(|n| count(n, "input_points")).transpose()?,
            up,
            precision: precision.parse::<Precision>().py()?,
            batch_size: count(batch_size, "batch_size")?,
            seed: crate::mesh::seed(seed)?,
            keep_input,
        };
        let inner = py
            .detach(|| match model {
                Some(path) => core_complete::Completer::from_checkpoint(path, options),
                None => core_complete::Completer::default_model(options),
            })
            .py()?;
        Ok(Completer { inner })
    }

    /// str: the checkpoint's path as given, or ``"gascn-cpu-default"`` for the bundled
    /// model.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// str: the device the network runs on (``"cpu"`` or ``"cuda:N"``; ``"auto"`` resolved).
    #[getter]
    fn device(&self) -> String {
        match self.inner.device() {
            tch::Device::Cpu => "cpu".to_owned(),
            tch::Device::Cuda(n) => format!("cuda:{n}"),
            other => format!("{other:?}").to_lowercase(),
        }
    }

    /// int: the fewest points an input cloud may have (k + 1 for the graph encoder's kNN
    /// graph).
    #[getter]
    fn min_points(&self) -> usize {
        self.inner.min_points()
    }

    /// int: M, the number of points of :attr:`Completion.coarse`.
    #[getter]
    fn coarse_points(&self) -> i64 {
        self.inner.config().coarse
    }

    /// int: F = M·g², the number of points of :attr:`Completion.fine`.
    #[getter]
    fn fine_points(&self) -> i64 {
        self.inner.config().fine_points()
    }

    /// int or None: the size every cloud is resampled to before the network.
    #[getter]
    fn input_points(&self) -> Option<usize> {
        self.inner.options().input_points
    }

    /// ``(x, y, z)`` or None: the scan's up direction, as given.
    #[getter]
    fn up(&self) -> Option<(f32, f32, f32)> {
        self.inner.options().up.map(|[x, y, z]| (x, y, z))
    }

    /// str: ``"fp32"`` or ``"bf16"``.
    #[getter]
    fn precision(&self) -> &'static str {
        self.inner.options().precision.name()
    }

    /// int: clouds per forward pass in :meth:`complete_batch`.
    #[getter]
    fn batch_size(&self) -> usize {
        self.inner.options().batch_size
    }

    /// int: the seed of the input resampling.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.options().seed
    }

    /// dict: the network's configuration (``ModelConfig`` of ``gascn-core``: ``encoder``,
    /// ``decoder``, ``k``, ``coarse``, ``grid_size``, ``grid_side``, layer widths, ...), as
    /// stored in the checkpoint; a fresh dict on every access.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = serde_json::to_string(self.inner.config())
            .map_err(|e| core_err(Error::invalid("config", e.to_string())))?;
        py.import("json")?.call_method1("loads", (json,))
    }

    /// Completes one partial scan.
    ///
    /// Args:
    ///     points: float32/float64 array of shape (N, 3), N ≥ :attr:`min_points`, in any
    ///         units and frame (metres from a depth camera, say).
    ///     camera: the camera centre that took the scan, ``(x, y, z)`` in the scan's frame and
    ///         units (``(0, 0, 0)`` for a cloud in the camera's own frame), or ``None``. Where
    ///         given, predicted points in space the camera saw to be empty (in front of the
    ///         scanned surface, or where it saw only background) are replaced by the scan's.
    ///
    /// Returns:
    ///     A :class:`Completion` in the input's units and frame, and at its precision: a
    ///     float64 input (UTM-like coordinates around 1e6, say) is centred and mapped back in
    ///     float64 and gives float64 ``fine`` and ``coarse``.
    ///
    /// Raises:
    ///     ShapeError: ``points`` is not an (N, 3) float array.
    ///     EmptyCloudError, NonFiniteError: no points, or a NaN/inf coordinate.
    ///     InvalidArgumentError: fewer than :attr:`min_points` points, or all points coincide;
    ///         a ``camera`` behind which scan points lie, or one given with ``keep_input=False``.
    ///     TorchError: libtorch failed.
    #[pyo3(signature = (points, camera = None))]
    fn complete(
        &self,
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        camera: Option<[f64; 3]>,
    ) -> PyResult<Completion> {
        let pts = coords(points, "points")?;
        let c = py
            .detach(|| self.inner.complete_seen_from(pts.coords(), camera))
            .py()?;
        Completion::from_core(py, c)
    }

    /// Completes many partial scans (each of its own size), :attr:`batch_size` per forward
    /// pass; each result is what :meth:`complete` gives that cloud (up to the rounding of the
    /// batched arithmetic).
    ///
    /// Args:
    ///     clouds: a sequence of float32/float64 arrays of shape (N_i, 3).
    ///     errors: ``"raise"``: the first unusable cloud (in order) raises its exception, the
    ///         message naming its position (``clouds[3]: ...``); ``"return"``: each unusable
    ///         cloud's exception instance takes its place in the list, and the other clouds are
    ///         completed.
    ///
    /// Returns:
    ///     One :class:`Completion` per cloud, in order (or, with ``errors="return"``, the
    ///     exception instance of each cloud that failed).
    ///
    /// Raises:
    ///     As :meth:`complete`, for the first bad cloud (with ``errors="raise"``).
    ///     InvalidArgumentError: ``errors`` is neither ``"raise"`` nor ``"return"``.
    #[pyo3(signature = (clouds, errors = "raise"))]
    fn complete_batch<'py>(
        &self,
        py: Python<'py>,
        clouds: Vec<Bound<'py, PyAny>>,
        errors: &str,
    ) -> PyResult<Vec<Py<PyAny>>> {
        let raise = match errors {
            "raise" => true,
            "return" => false,
            other => {
                return Err(core_err(Error::invalid(
                    "errors",
                    format!("{other:?}: expected \"raise\" or \"return\""),
                )));
            }
        };
        // A cloud that is not an (N, 3) float array fails alone, like a core error. When raising,
        // the clouds after it are not needed: the first failure in order is the one raised.
        let mut converted: Vec<PyResult<Cloud>> = Vec::with_capacity(clouds.len());
        for (i, c) in clouds.iter().enumerate() {
            let r = coords(c, &format!("clouds[{i}]"));
            let failed = r.is_err();
            converted.push(r);
            if raise && failed {
                break;
            }
        }
        let good: Vec<Coords<'_>> = converted
            .iter()
            .filter_map(|r| r.as_ref().ok().map(Cloud::coords))
            .collect();
        let mut done = py
            .detach(|| self.inner.complete_batch_coords(&good))
            .into_iter();
        let mut out = Vec::with_capacity(converted.len());
        for (i, r) in converted.into_iter().enumerate() {
            let item = match r {
                Err(e) => Err(e),
                // One result per good cloud, in order.
                Ok(_) => match done.next() {
                    Some(Ok(c)) => Ok(Completion::from_core(py, c)?),
                    Some(Err(e)) => Err(core_err_in(e, &format!("clouds[{i}]"))),
                    None => Err(core_err_in(
                        Error::invalid("clouds", "not completed"),
                        &format!("clouds[{i}]"),
                    )),
                },
            };
            out.push(match item {
                Ok(c) => Py::new(py, c)?.into_any(),
                Err(e) if raise => return Err(e),
                Err(e) => e.into_value(py).into_any(),
            });
        }
        Ok(out)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let name = self.inner.name().into_pyobject(py)?.repr()?;
        let o = self.inner.options();
        let input_points = o
            .input_points
            .map_or_else(|| "None".to_owned(), |n| n.to_string());
        let up =
            o.up.map_or_else(|| "None".to_owned(), |[x, y, z]| format!("({x}, {y}, {z})"));
        Ok(format!(
            "Completer(model={name}, device='{}', input_points={input_points}, up={up}, \
             precision='{}', batch_size={}, seed={})",
            self.device(),
            o.precision.name(),
            o.batch_size,
            o.seed
        ))
    }
}

/// Sets the number of threads libtorch uses for the network (intra-op parallelism), for the
/// whole process: every :class:`Completer` in it shares them.
///
/// Set it before the first completion. Useful where several processes share a machine
/// (Ray actors, a worker pool): each takes its own slice of the cores instead of all of them.
///
/// Args:
///     n: threads, at least 1.
///
/// Raises:
///     InvalidArgumentError: ``n`` < 1.
#[pyfunction]
pub(crate) fn set_num_threads(n: i64) -> PyResult<()> {
    if n < 1 {
        return Err(core_err(Error::invalid(
            "n",
            format!("{n} threads; need at least 1"),
        )));
    }
    tch::set_num_threads(i32::try_from(n).unwrap_or(i32::MAX));
    Ok(())
}

/// The number of threads libtorch uses for the network in this process (see
/// :func:`set_num_threads`).
#[pyfunction]
pub(crate) fn get_num_threads() -> i64 {
    i64::from(tch::get_num_threads())
}
