//! The Python exception hierarchy and the one mapping from [`gascn_core::Error`] to it.
//!
//! ```text
//! GascnError(Exception)
//! ├── InvalidArgumentError(GascnError, ValueError)   Error::InvalidArgument
//! ├── ShapeError(GascnError, ValueError)             Error::Shape, and array arguments of the wrong shape/dtype
//! ├── EmptyCloudError(GascnError, ValueError)        Error::EmptyCloud
//! ├── NonFiniteError(GascnError, ValueError)         Error::NonFinite
//! ├── FormatError(GascnError, ValueError)            Error::Format (a malformed file)
//! ├── UnsupportedError(GascnError, ValueError)       Error::Unsupported
//! └── TorchError(GascnError, RuntimeError)           Error::Torch
//! Error::Io → FileNotFoundError, PermissionError, IsADirectoryError, ... (by io::ErrorKind)
//! ```
//!
//! The subclasses inherit from a builtin as well (so `except ValueError` keeps working), which
//! `create_exception!` cannot express; the classes are therefore made once with `type(name,
//! bases, namespace)` and kept in a [`PyOnceLock`].

use gascn_core::Error;
use pyo3::exceptions::{
    PyFileExistsError, PyFileNotFoundError, PyIsADirectoryError, PyNotADirectoryError, PyOSError,
    PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created on first use (module import at the latest).
pub(crate) struct Exceptions {
    base: Py<PyType>,
    invalid_argument: Py<PyType>,
    shape: Py<PyType>,
    empty_cloud: Py<PyType>,
    non_finite: Py<PyType>,
    format: Py<PyType>,
    unsupported: Py<PyType>,
    torch: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

/// `type(name, bases, {"__module__": "gascn", "__doc__": doc})`.
fn new_class<'py>(
    py: Python<'py>,
    name: &str,
    bases: &[&Bound<'py, PyType>],
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "gascn")?;
    ns.set_item("__doc__", doc)?;
    let bases = PyTuple::new(py, bases)?;
    let class = py.get_type::<PyType>().call1((name, bases, ns))?;
    Ok(class.cast_into::<PyType>()?.unbind())
}

impl Exceptions {
    pub(crate) fn get(py: Python<'_>) -> PyResult<&Exceptions> {
        EXCEPTIONS.get_or_try_init(py, || {
            let base = new_class(
                py,
                "GascnError",
                &[&py.get_type::<pyo3::exceptions::PyException>()],
                "Base class of every error gascn raises (other than the OSError family for \
                 file-system failures).",
            )?;
            let b = base.bind(py);
            let value = py.get_type::<PyValueError>();
            let runtime = py.get_type::<PyRuntimeError>();
            let sub = |name: &str, builtin: &Bound<'_, PyType>, doc: &str| {
                new_class(py, name, &[b, builtin], doc)
            };
            Ok(Exceptions {
                invalid_argument: sub(
                    "InvalidArgumentError",
                    &value,
                    "An argument is out of its valid range (k = 0, k larger than the cloud, a \
                     non-positive tau, an unknown format name, mismatched lengths, ...).",
                )?,
                shape: sub(
                    "ShapeError",
                    &value,
                    "An array argument has the wrong number of dimensions, shape or dtype.",
                )?,
                empty_cloud: sub(
                    "EmptyCloudError",
                    &value,
                    "A point cloud that must hold at least one point holds none.",
                )?,
                non_finite: sub(
                    "NonFiniteError",
                    &value,
                    "A coordinate is NaN or infinite (also raised for float64 values beyond the \
                     float32 range).",
                )?,
                format: sub(
                    "FormatError",
                    &value,
                    "A file is not a valid file of the format it claims to be (the message names \
                     the file and what is wrong).",
                )?,
                unsupported: sub(
                    "UnsupportedError",
                    &value,
                    "A valid file or request uses a feature gascn does not support (an unknown \
                     extension, an NPY dtype other than float32/float64, ...).",
                )?,
                torch: sub("TorchError", &runtime, "libtorch reported an error.")?,
                base,
            })
        })
    }

    /// `(Python name, class)` of every exception, for the module's namespace.
    pub(crate) fn all(&self) -> [(&'static str, &Py<PyType>); 8] {
        [
            ("GascnError", &self.base),
            ("InvalidArgumentError", &self.invalid_argument),
            ("ShapeError", &self.shape),
            ("EmptyCloudError", &self.empty_cloud),
            ("NonFiniteError", &self.non_finite),
            ("FormatError", &self.format),
            ("UnsupportedError", &self.unsupported),
            ("TorchError", &self.torch),
        ]
    }
}

/// The error raised for `e`: the one place a core error becomes a Python exception.
///
/// Messages are the core's `Display` strings (which name the file or argument), except for
/// `Error::Io`, which becomes the matching `OSError` subclass with `errno`, `strerror` and
/// `filename` set, so its `str()` reads as Python's own (`[Errno 2] No such file or
/// directory: 'x.ply'`).
pub(crate) fn core_err(e: Error) -> PyErr {
    mapped(e, None)
}

/// [`core_err`] for one item of a batch: the same exception class, its message prefixed with
/// `context` (e.g. `clouds[3]: ...`), so a user can tell which item failed. `Error::Io` keeps
/// Python's own `OSError` message (which names the file).
pub(crate) fn core_err_in(e: Error, context: &str) -> PyErr {
    mapped(e, Some(context))
}

fn mapped(e: Error, context: Option<&str>) -> PyErr {
    let message = match context {
        None => e.to_string(),
        Some(c) => format!("{c}: {e}"),
    };
    Python::attach(|py| {
        let Ok(exc) = Exceptions::get(py) else {
            return PyRuntimeError::new_err(message);
        };
        let class = match &e {
            Error::Io { path, source } => return io_err(py, path, source),
            Error::InvalidArgument { .. } => &exc.invalid_argument,
            Error::Shape { .. } => &exc.shape,
            Error::EmptyCloud { .. } => &exc.empty_cloud,
            Error::NonFinite { .. } => &exc.non_finite,
            Error::Format { .. } => &exc.format,
            Error::Unsupported { .. } => &exc.unsupported,
            Error::Torch(_) => &exc.torch,
            // `Error` is #[non_exhaustive]: a variant added later is still a GascnError.
            _ => &exc.base,
        };
        PyErr::from_type(class.bind(py).clone(), message)
    })
}

/// `OSError` (or the subclass the `io::ErrorKind` names) for a failed file operation on `path`.
fn io_err(py: Python<'_>, path: &std::path::Path, source: &std::io::Error) -> PyErr {
    use std::io::ErrorKind as K;
    let mut strerror = source.to_string();
    // std appends " (os error N)" to OS messages; Python's OSError shows `[Errno N]` instead.
    if let Some(errno) = source.raw_os_error() {
        if let Some(stripped) = strerror.strip_suffix(&format!(" (os error {errno})")) {
            strerror = stripped.to_owned();
        }
    }
    let filename = path.as_os_str();
    macro_rules! raise {
        ($ty:ty) => {
            match source.raw_os_error() {
                Some(errno) => <$ty>::new_err((errno, strerror, filename.to_owned())),
                None => {
                    let err = <$ty>::new_err(format!("{}: {strerror}", path.display()));
                    // Best effort: a failure to set the attribute leaves the message intact.
                    let _ = err.value(py).setattr("filename", filename);
                    err
                }
            }
        };
    }
    match source.kind() {
        K::NotFound => raise!(PyFileNotFoundError),
        K::PermissionDenied => raise!(PyPermissionError),
        K::IsADirectory => raise!(PyIsADirectoryError),
        K::NotADirectory => raise!(PyNotADirectoryError),
        K::AlreadyExists => raise!(PyFileExistsError),
        _ => raise!(PyOSError),
    }
}

/// A `ShapeError` for an array argument: `what` names the argument as the caller wrote it.
pub(crate) fn shape_err(what: &str, expected: &str, got: &str) -> PyErr {
    Python::attach(|py| match Exceptions::get(py) {
        Ok(exc) => PyErr::from_type(
            exc.shape.bind(py).clone(),
            format!("argument `{what}`: expected {expected}, got {got}"),
        ),
        Err(e) => e,
    })
}

/// Shorthand for `map_err(core_err)` on core results.
pub(crate) trait IntoPyResult<T> {
    /// The result with a core error turned into its Python exception.
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for gascn_core::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(core_err)
    }
}
