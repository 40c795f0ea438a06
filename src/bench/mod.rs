//! `mpcrl bench`: the latency targets, measured in one run.
//!
//! - cost+gradient of the actor per controller at N = 12 (median of batches);
//! - per-step latency of every backend warm-started in closed loop: the states of the embedded
//!   dataset replayed (identical states for every backend), MPC at N = 12, with the share of
//!   steps whose objective is within 1e-6 relative of the best backend's;
//! - one TD critic update (M = 10, 15 features);
//! - cold solves from zero of the oracle cases (../shared/oracle/cases.json), per case and backend;
//! - growth with the horizon: N = 2 … 48, the replay's median latency and cost+gradient time,
//!   with the exponent of a least-squares fit latency ∝ N^p;
//! - the long horizon (N = 12): every backend naming a stopping tolerance at its defaults and at
//!   a tolerance matched to the harness's verification (the loosest of a grid at which every
//!   cold oracle solve is verified; the gap to the oracle there is a column), cold and warm, and
//!   closed-loop MPC episodes per SQP variant (sqp-rti's cost against sqp's).
//!
//! Rows are keyed by backend (and variant: defaults or matched tolerance); the backends are
//! those of [`BenchOptions`], by default every registered one. PANOC is the external peer
//! ([`PEER`]) the others are set against.

pub mod fine;
mod long_horizon;
mod markdown;
mod measure;
mod oracle;
pub mod peers;
mod run;
pub mod targets;
mod write;

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::BackendKind;

pub use markdown::markdown;
pub use measure::{filled_critic, spec, SLOW_STEP_S, TOLERANCES};
pub use run::{run, BenchOptions};
pub use write::{run_into, write};

use crate::accuracy::EqualAccuracy;
use crate::input::InputError;
use crate::runner::SolveCounts;

/// The starts of the closed-loop episodes (those of `experiments/paper.toml`).
pub const CLOSED_LOOP_STARTS: [[f64; 3]; 4] = [
    [-2.0, -2.0, 0.0],
    [2.0, -2.0, std::f64::consts::FRAC_PI_2],
    [-2.0, 2.0, -std::f64::consts::FRAC_PI_2],
    [2.0, 2.0, std::f64::consts::PI],
];

/// Passes over the replayed states behind each warm-step median (every backend at its defaults
/// and at its matched tolerance, but one slower than [`SLOW_STEP_S`] a step, timed in one pass): the configurations take turns pass by pass and the median is taken over the step times
/// of all passes, so that a burst of load on a shared machine lasting one backend's pass
/// (100–800 ms) cannot fall on one backend alone.
pub const WARM_PASSES: usize = 7;

/// Passes over the first 100 replayed states behind each point of the growth sweep (as
/// [`WARM_PASSES`]: the backends take turns, the median pools all passes).
pub const SCALING_PASSES: usize = 3;

/// The external peer the bench sets the other backends against.
pub const PEER: BackendKind = BackendKind::PANOC;

/// The oracle cases of the shared folder (`../shared/oracle/cases.json` beside the crate), when
/// present.
pub fn default_cases() -> Option<std::path::PathBuf> {
    let p =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/oracle/cases.json");
    p.exists().then_some(p)
}

/// Reads IPOPT's measured medians per case: a JSON object `{"case index": seconds}` (from
/// `benches/peers`); keys that are not case indices are left out.
pub fn read_ipopt(path: &Path) -> Result<BTreeMap<usize, f64>, InputError> {
    let m: BTreeMap<String, f64> = crate::input::read_json(path)?;
    Ok(m.into_iter()
        .filter_map(|(k, v)| k.parse().ok().map(|k| (k, v)))
        .collect())
}
