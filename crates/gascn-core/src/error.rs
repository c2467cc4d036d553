//! The one error type of `gascn-core`.
//!
//! Every failure a user's data or arguments can cause is a variant with structured fields, so the
//! CLI and the Python bindings can map it once (to an exit code, to a `GascnError` subclass)
//! without parsing messages. Nothing in the core panics on user input.

use std::path::PathBuf;

/// Result alias used throughout `gascn-core`.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in `gascn-core`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused a file operation (missing file, permission, disk full).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file the operation was about.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },

    /// A file exists but its content is not a valid file of the format it claims to be.
    #[error("{}: invalid {format} file: {problem}", path.display())]
    Format {
        /// The file being read.
        path: PathBuf,
        /// The format the reader expected (`"PLY"`, `"PCD"`, `"NPY"`, `"XYZ"`, ...).
        format: &'static str,
        /// What is wrong, in words a user can act on (with a line or byte offset where known).
        problem: String,
    },

    /// A valid file uses a feature gascn does not read or write (e.g. an NPY dtype other than
    /// float32/float64, a PCD field type wider than 8 bytes, an unknown extension).
    #[error("{}: unsupported: {what}", path.display())]
    Unsupported {
        /// The file concerned.
        path: PathBuf,
        /// What is not supported.
        what: String,
    },

    /// A point cloud that must hold at least one point holds none.
    #[error("{what}: the point cloud is empty")]
    EmptyCloud {
        /// Which input (e.g. `"prediction"`, `"points"`, a file name).
        what: String,
    },

    /// A coordinate is NaN or infinite.
    #[error("{what}: point {index} has a non-finite coordinate {value:?}")]
    NonFinite {
        /// Which input.
        what: String,
        /// Index of the first offending point.
        index: usize,
        /// The offending point.
        value: [f32; 3],
    },

    /// A function argument is out of its valid range (k = 0, k larger than the cloud, a grid of
    /// size 0, mismatched lengths, ...).
    #[error("invalid argument `{name}`: {problem}")]
    InvalidArgument {
        /// The argument's name as it appears in the API.
        name: &'static str,
        /// Why it is invalid.
        problem: String,
    },

    /// A tensor has the wrong shape, dtype or device for the operation.
    #[error("tensor `{name}`: expected {expected}, got {got}")]
    Shape {
        /// The tensor's role (e.g. `"points"`).
        name: &'static str,
        /// What was expected, e.g. `"[B, N, 3] float"`.
        expected: String,
        /// What was given.
        got: String,
    },

    /// libtorch reported an error.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl Error {
    /// Builds an [`Error::InvalidArgument`].
    pub fn invalid(name: &'static str, problem: impl Into<String>) -> Self {
        Error::InvalidArgument {
            name,
            problem: problem.into(),
        }
    }

    /// Builds an [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Builds an [`Error::Format`] for `path`.
    pub fn format(
        path: impl Into<PathBuf>,
        format: &'static str,
        problem: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.into(),
            format,
            problem: problem.into(),
        }
    }
}
