//! How the library reports progress: through an observer the caller passes in. The library
//! never prints; the CLI renders the observer as an indicatif bar (`cli::progress`), tests and
//! nested runs pass [`Silent`].

use std::fmt::Debug;
use std::sync::Arc;

/// An observer of a long operation: `begin` with the number of units, `phase` when the kind of
/// work changes, `advance` after each unit (from any thread), `end` once.
pub trait Progress: Send + Sync + Debug {
    /// The operation starts, with `total` units of work.
    fn begin(&self, _total: u64) {}
    /// The work now done is `name` (for example `episodes`, `probes and replays`).
    fn phase(&self, _name: &str) {}
    /// `n` more units are done.
    fn advance(&self, _n: u64) {}
    /// The operation ended (successfully or not, when it returns normally).
    fn end(&self) {}
    /// Something the user should read now (a merge's count, a stale lock taken over, where a
    /// baseline runs), one line.
    fn note(&self, _line: &str) {}
}

/// Reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {}

/// The shared observer that reports nothing.
pub fn silent() -> Arc<dyn Progress> {
    Arc::new(Silent)
}
