//! The host's error type: what failed, where (file, key), and why.

use std::path::PathBuf;

/// Errors of the host crate and the CLI.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scenario file could not be parsed or has a bad value.
    #[error("scenario {file}: {message}")]
    Scenario {
        /// The scenario file.
        file: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The core rejected an input.
    #[error("core: {0}")]
    Core(#[from] isnc_core::Error),
    /// Drawing a figure failed.
    #[error("plot {path}: {message}")]
    Plot {
        /// The figure file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// A reference solver failed (could not be set up, or a status other than solved or
    /// infeasible).
    #[error("{solver}: {message}")]
    Solver {
        /// Which solver and problem.
        solver: &'static str,
        /// The status or error it returned.
        message: String,
    },
    /// A slot-problem file is malformed.
    #[error("slot {path}: {message}")]
    Slot {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A model file is malformed or a model cannot be quantized.
    #[error("model: {message}")]
    Model {
        /// What is wrong.
        message: String,
    },
    /// The training library failed.
    #[error("training: {message}")]
    Training {
        /// The library's message.
        message: String,
    },
    /// Building or running the firmware under QEMU failed, or its output was not understood.
    #[error("firmware: {message}")]
    Firmware {
        /// What went wrong.
        message: String,
    },
    /// A fault that `isnc stress` injects (an on-board stage made to fail).
    #[error("injected fault: {what}")]
    Injected {
        /// What the fault did.
        what: &'static str,
    },
    /// A command-line argument is out of range.
    #[error("argument {name}: {message}")]
    Argument {
        /// The argument.
        name: &'static str,
        /// Why it was rejected.
        message: String,
    },
}

/// Result with the host's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error at `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
