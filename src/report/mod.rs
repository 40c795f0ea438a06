//! The JSON performance report (schema version 2, documented in `reports/README.md`), split by
//! concern: [`schema`] (the types), [`aggregate`] (episodes → groups), [`markdown`] (tables),
//! [`compare`] (two reports), [`tidy`] (CSV tables), [`html`] (the page) and [`io`] (loading).

pub mod aggregate;
pub mod claims;
pub mod compare;
pub mod html;
pub mod io;
pub mod learning;
pub mod manifest;
pub mod markdown;
pub mod tidy;
pub mod tune;

pub use aggregate::{build, stabilisation_time, timing_note};
pub use compare::{compare, compare_within};
pub use io::load;
pub use markdown::summarize;
