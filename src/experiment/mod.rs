//! The paper's protocol as one command: controllers × backends × horizons × starts × runs on the
//! model plant, RQL/SQL with an online and a pre-trained critic, objective-gap probes on common
//! states, and a replay section over the embedded dataset. The experiment file's form is
//! [`crate::config`]'s; the result types are [`crate::results`]'.
//!
//! Every finished episode is written to `<out>/episodes/<id>.json` at once (through a temporary
//! file and a rename), so a run that is killed leaves only whole files; running it again reuses
//! every episode whose stored settings equal the planned ones and computes only the rest.

mod execute;
pub mod job;
mod plan;
mod probes;
pub mod single;

pub use execute::{run, RunOptions};
pub use plan::{plan, plan_learning, Planned};
