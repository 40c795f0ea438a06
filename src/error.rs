//! The harness's error type: bad input, a backend that could not be built or run, and output I/O.
//!
//! [`InputError`] (defined in [`crate::problem`], re-exported here) names the file, line or field
//! of bad input. [`HarnessError`] adds what is not the user's input: a backend that refused its
//! settings or problem, and writing outputs.

use mpcrl_solvers::{BackendKind, SolverError};

pub use crate::problem::InputError;

/// Everything that can stop a harness operation.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// Bad input (file, line or field named).
    #[error(transparent)]
    Input(#[from] InputError),
    /// A backend could not be built or could not run.
    #[error("backend {backend}: {source}")]
    Solver {
        /// Which backend.
        backend: BackendKind,
        /// Why.
        source: SolverError,
    },
    /// Writing an output (a report, step records, an episode file) failed.
    #[error("{path}: {source}")]
    Io {
        /// What was being written.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Anything else the harness itself could not do (thread pool, serialisation).
    #[error("{what}: {msg}")]
    Internal {
        /// What failed.
        what: String,
        /// Why.
        msg: String,
    },
}

impl HarnessError {
    /// An output I/O error at `path`.
    pub fn io(path: impl std::fmt::Display, source: std::io::Error) -> Self {
        HarnessError::Io {
            path: path.to_string(),
            source,
        }
    }
}
